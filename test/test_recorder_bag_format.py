"""A bag of the recorder node, over real DDS, as Jazzy's rosbag2 writes it (issue 12 item 8).

The recorder starts before its publisher exists (nothing to discover yet), then a
publisher offering best-effort, volatile (unlike anything the suite's nodes offer)
sends samples. The bag,
opened by ``rosbags`` and by the ``mcap`` reader, must name ``ros_distro: jazzy``,
carry each channel's ``topic_type_hash`` (rosidl's, from the installed
``Sample.json``) and store for sma/sample the QoS that publisher offered, and
for sma/command, which no one published, what the suite's controller offers.
"""

from pathlib import Path
import signal
import sys

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'test'))
from test_bag_format import _mcap_view  # noqa: E402
from test_bag_format import _rosidl_hash  # noqa: E402

from test_recorder_process import _publish  # noqa: E402
from test_recorder_process import _start_recorder  # noqa: E402

pytestmark = pytest.mark.ros


def test_recorder_bag_stores_the_publisher_qos_found_after_it_started(start_executable, ros_env,
                                                                        tmp_path):
    from rosbags.rosbag2 import Reader
    bag = tmp_path / 'bag'
    rec_proc = _start_recorder(start_executable, bag)     # no publisher yet
    published, first_ns, _ = _publish(ros_env, 600, tmp_path, '--reliability', 'best_effort',
                                      '--linger', '0.5')
    rec_proc.send_signal(signal.SIGINT)
    assert rec_proc.wait(30) == 0
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['ros_distro'] == 'jazzy'
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert topics['/sma/sample']['message_count'] == published
    (q,) = topics['/sma/sample']['topic_metadata']['offered_qos_profiles']
    # the publisher's offer as the ROS graph reports it, learnt after the recorder started:
    # DDS discovery carries no history depth (Fast DDS: unknown, 0), as in rosbag2's own bags,
    # and durations as the middleware resolved them (an unset deadline: infinite)
    assert (q['reliability'], q['durability']) == ('best_effort', 'volatile')
    assert q['depth'] in (0, 1000) and q['history'] in ('unknown', 'keep_last')
    assert q['deadline'] == {'sec': 9223372036, 'nsec': 854775807}, 'from the graph, not a default'
    (c,) = topics['/sma/command']['topic_metadata']['offered_qos_profiles']
    assert (c['reliability'], c['durability'], c['depth']) == ('reliable', 'volatile', 10), \
        "no publisher: what the suite's controller offers (contract.COMMAND_QOS)"
    rosidl = _rosidl_hash('sma_msgs/msg/Sample')
    assert rosidl is not None, "the workspace's Sample.json (./sma test builds it)"
    assert topics['/sma/sample']['topic_metadata']['type_description_hash'] == rosidl
    with Reader(bag) as r:
        assert r.ros_distro == 'jazzy'
        assert r.start_time <= first_ns + 10**9 and r.start_time > first_ns - 10**9
        conn = next(x for x in r.connections if x.topic == '/sma/sample')
        assert conn.digest == rosidl
        (rq,) = conn.ext.offered_qos_profiles
        assert rq.reliability.name == 'BEST_EFFORT' and rq.durability.name == 'VOLATILE'
        assert sum(1 for x, _, _ in r.messages() if x.topic == '/sma/sample') == published
    header, channels, _, metadata, decoded = _mcap_view(bag)
    assert header.profile == 'ros2' and metadata['rosbag2']['ROS_DISTRO'] == 'jazzy'
    assert channels['/sma/sample'].metadata['topic_type_hash'] == rosidl
    assert yaml.safe_load(channels['/sma/sample'].metadata['offered_qos_profiles']) == [q]
    seqs = [d.sequence for topic, _, _, d in decoded if topic == '/sma/sample']
    assert seqs == list(range(published)), 'mcap_ros2 decodes every sample, in order'
