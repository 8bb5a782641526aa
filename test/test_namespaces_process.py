"""Names and namespaces (issue 12 item 2): two simulated actuators on one ROS domain at once.

Each actuator is a namespace (``-r __ns:=/left``, ``-r __ns:=/right``) holding its plant,
its controller and its recorder, started with the same relative names; nothing else is
remapped. The two benches differ, so a sample that crossed over would show: the left plant runs
the rig ``torque`` (elastic load: its load cell reads k_load theta) and its controller
holds +0.2 rad; the right one runs the rig ``default`` (no load) and holds -0.2 rad.
Each bag must hold its own namespace's topics only and every sample of its own plant:
one run with no sequence gap, every stamp on that plant's own grid (origin + k / rate:
the other plant's origin is another), its rig, and its controller holding its angle.
The loops run at 100 Hz (this is a test of names; two 500 Hz benches and their recorders
are more than a loaded 2-core machine carries). ``/diagnostics`` and ``/clock`` stay
absolute by ROS convention; the drivers name their statuses ``left/plant: drive``.
"""

import signal
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

BENCHES = {'left': ('torque', 0.2), 'right': ('default', -0.2)}
RATE = 100.0
SECONDS = 6.0


def _start_bench(start_executable, favour, ns, rig, angle, bag):
    remap = ['-r', f'__ns:=/{ns}']
    rate = ['-p', f'rate_hz:={RATE}']
    recorder = favour(start_executable(
        'sma_identification', 'recorder', '--ros-args', *remap, '-p', 'autostart:=true',
        '-p', f'bag_path:={bag}', '-p', 'stats_period:=0.5',
        '-p', 'topics:=[sma/sample, sma/command, sma/rig, /diagnostics]'))
    plant = favour(start_executable('sma_plant', 'plant', '--ros-args', *remap, *rate,
                                    '-p', f'rig:={rig}', '-p', f'initial_angle:={angle}'))
    ctrl = favour(start_executable('sma_control', 'controller', '--ros-args', *remap, *rate,
                                   '-p', f'reference.offset:={angle}'))
    return recorder, plant, ctrl


def test_two_namespaced_actuators_share_a_domain_without_cross_talk(start_executable, favour,
                                                                     tmp_path):
    from rosbags.rosbag2 import Reader
    from sma_core.bag import read_bag
    from sma_core.rig import load_rig
    procs = {ns: _start_bench(start_executable, favour, ns, rig, angle, tmp_path / ns)
             for ns, (rig, angle) in BENCHES.items()}
    for ns, (recorder, plant, ctrl) in procs.items():
        started = ctrl.wait_for_log(r'control at 100 Hz.*model on the rig (\S+) \(announced',
                                    timeout=120)
        assert started.group(1).endswith(f'{BENCHES[ns][0]}.yaml'), (ns, started.group(0))
        plant.wait_for_log(rf'publishing /{ns}/sma/sample at 100 Hz', timeout=60)
        recorder.wait_for_log(rf'first message on /{ns}/sma/command', timeout=60)
    time.sleep(SECONDS)
    for recorder, _, _ in procs.values():
        recorder.send_signal(signal.SIGINT)
    for recorder, _, _ in procs.values():
        assert recorder.wait(timeout=60) == 0
    for ns, (rig, angle) in BENCHES.items():
        bag = tmp_path / ns
        with Reader(bag) as reader:
            topics = {c.topic for c in reader.connections if c.msgcount}
        assert {f'/{ns}/sma/sample', f'/{ns}/sma/command', f'/{ns}/sma/rig'} <= topics, topics
        other = 'right' if ns == 'left' else 'left'
        assert not [t for t in topics if t.startswith(f'/{other}/')], topics
        rec = read_bag(bag, on_gap='split')
        assert len(rec.segments) == 1 and rec.meta['lost_samples'] == 0, 'one run, every sample'
        assert len(rec) > 0.8 * RATE * SECONDS
        steps_ns = np.round(rec.t * 1e9).astype(np.int64)
        assert np.all(steps_ns % round(1e9 / RATE) == 0), f"{ns}: a stamp off its plant's grid"
        theta = rec['theta']
        assert rec.rig.to_mapping() == load_rig(rig).to_mapping(), 'its own rig, recorded'
        enabled = rec['safety'] == 0
        assert enabled.mean() > 0.5, f'{ns}: its controller drove it'
        held = theta[enabled][-int(RATE):]
        print(f'{ns}: {len(rec)} samples, drive enabled {enabled.mean():.1%}, theta over the '
              f'last second {held.mean():+.4f} rad (reference {angle:+.1f})')
        assert abs(held.mean() - angle) < 0.02
        k_load = load_rig(rig).k_load     # the load cell reads k_load theta (+ its noise)
        torque = rec['torque'][enabled][-int(RATE):]
        assert abs(torque.mean() - k_load * held.mean()) < 1e-3, (ns, torque.mean())
        cmd = rec.meta['command']['t']
        assert cmd.size > 0.5 * RATE * SECONDS, f'{ns}: its commands recorded'
    for _, plant, _ in procs.values():
        text = plant.read_log()
        assert 'Traceback' not in text
