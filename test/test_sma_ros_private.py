"""The one seam to rclpy's private API (sma_ros.rclpy_private), pinned to the rclpy version.

On the rclpy the private paths were verified on (requirements/ros-jazzy.txt pins the wheel
ros-rclpy==7.1.6, which carries rclpy 7.1.5) the seam uses them; on any other version, or
with SMA_ROS_PUBLIC_API=1, it falls back to the public API. Both paths carry real messages
between a publisher and a subscription over DDS here (the public one in a process of its
own, where the fallback is chosen at import).
"""

import pathlib
import subprocess
import sys
import textwrap

import pytest
from sma_ros import rclpy_private

pytestmark = pytest.mark.ros
REQUIREMENTS = pathlib.Path(__file__).resolve().parents[1] / 'requirements' / 'ros-jazzy.txt'

ROUND_TRIP = textwrap.dedent('''
    import time
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64
    from sma_ros import rclpy_private
    from sma_ros.outbox import Outbox
    from sma_ros.polled import PolledSubscription
    from sma_ros.profiles import COMMAND_QOS

    def round_trip(n=50):
        """n messages through the outbox and two polled subscriptions, one of them giving
        each message's info; what arrived, and per message whether the info had its
        reception stamp (the instant a driver measures a command's latency to)."""
        context = Context()
        rclpy.init(context=context)
        node = rclpy.create_node('seam_test', context=context)
        pub = node.create_publisher(Float64, 'seam_test', COMMAND_QOS)
        sub = PolledSubscription(node, Float64, 'seam_test', COMMAND_QOS)
        with_info = PolledSubscription(node, Float64, 'seam_test', COMMAND_QOS, with_info=True)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        outbox = Outbox()
        got, infos = [], []
        for k in range(n):
            outbox.publish(pub, Float64(data=float(k)))
            outbox.flush(1.0)
            end = time.monotonic() + 5
            while (len(got) <= k or len(infos) <= k) and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.01)   # runs the public path's callbacks
                got += [m.data for m in sub.take_all()]
                now = time.time_ns()
                infos += [(m.data, 0 < i['received_timestamp'] <= now)
                          for m, i in with_info.take_all()]
        outbox.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        return sub.private, got, infos
''')


def _round_trip():
    scope = {}
    exec(ROUND_TRIP, scope)
    return scope['round_trip']()


def test_the_pinned_wheel_carries_a_verified_rclpy():
    pinned = [line.split('==')[1].strip() for line in REQUIREMENTS.read_text().splitlines()
              if line.startswith('ros-rclpy==')]
    assert pinned == ['7.1.6']
    if rclpy_private.rclpy_version() in rclpy_private.VERIFIED_RCLPY:
        assert rclpy_private.PRIVATE, rclpy_private.WHY_PUBLIC
    else:   # another rclpy: the public API, and why
        assert not rclpy_private.PRIVATE
        assert rclpy_private.rclpy_version() in rclpy_private.WHY_PUBLIC


def test_the_private_paths_carry_every_message_in_order():
    if not rclpy_private.PRIVATE:
        pytest.skip(f'private paths not in use here: {rclpy_private.WHY_PUBLIC}')
    private, got, infos = _round_trip()
    assert private and got == [float(k) for k in range(50)]
    assert infos == [(float(k), True) for k in range(50)]


def test_the_public_fallback_carries_every_message_in_order(ros_env, tmp_path):
    script = tmp_path / 'public.py'
    script.write_text(ROUND_TRIP + textwrap.dedent("""
        assert not rclpy_private.PRIVATE and rclpy_private.WHY_PUBLIC == 'SMA_ROS_PUBLIC_API=1'
        private, got, infos = round_trip()
        assert not private, 'the polled subscription took the public path'
        assert got == [float(k) for k in range(50)], got
        assert infos == [(float(k), True) for k in range(50)], infos
        print('public ok', len(got))
    """))
    out = subprocess.run([sys.executable, str(script)], env=dict(ros_env, SMA_ROS_PUBLIC_API='1'),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and 'public ok 50' in out.stdout, out.stdout + out.stderr
