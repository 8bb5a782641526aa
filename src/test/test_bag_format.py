"""Bags as rosbag2 of ROS 2 Jazzy writes them (issue 12 item 8), checked by two readers.

What the suite writes (``BagWriter``, ``write_bag``) is opened by ``rosbags`` and,
independently, by the ``mcap`` library's reader with ``mcap_ros2``'s own CDR
decoder; both must see ``ros_distro: jazzy``, each channel's ``topic_type_hash``
(the RIHS01 hash rosidl generates, from the installed ``Sample.json`` when the
workspace is built), the offered QoS given (also one known only after the topic
was added: a recorder started before its publisher), and a real start time.
"""

import json
import math
import os
import sqlite3
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from sma_core import bag as smabag
from sma_core.bag import BagWriter, read_bag, write_bag
from sma_core.record import Record

T0 = 1_700_000_000_000_000_000
DRIVER_QOS = {"history": "keep_last", "depth": 5000, "reliability": "reliable",
              "durability": "transient_local"}


def _sample_raw(store, k, ns):
    types = store.types
    msg = types["sma_msgs/msg/Sample"](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id="sma_shaft"),
        sequence=k, theta=1e-3 * k, torque=math.nan, temperature_a=30.0, temperature_b=31.0,
        current_a=0.45, current_b=0.35, u=0.5, u_requested=0.5, safety=0)
    return bytes(store.serialize_cdr(msg, "sma_msgs/msg/Sample"))


def _rosidl_hash(type_name):
    """The hash rosidl generated for the type (None when the workspace is not built)."""
    pkg, _, name = type_name.split("/")
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        f = Path(prefix) / "share" / pkg / "msg" / f"{name}.json"
        if f.is_file():
            return {h["type_name"]: h["hash_string"]
                    for h in json.loads(f.read_text())["type_hashes"]}[type_name]
    return None


def _mcap_view(bag):
    """(header, {topic: channel}, {topic: schema}, metadata records, decoded messages) of
    the bag's MCAP file, as the ``mcap`` library reads it."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    (file,) = sorted(Path(bag).glob("*.mcap"))
    with open(file, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        decoded = [(ch.topic, msg.log_time, msg.publish_time, dec)
                   for _, ch, msg, dec in reader.iter_decoded_messages()]
    return header, channels, schemas, metadata, decoded


def test_recorder_style_bag_as_jazzy_writes_it(tmp_path):
    """A bag written as the recorder writes it, QoS known only when the first message came."""
    from rosbags.rosbag2 import Reader
    store = smabag.suite_typestore()
    discovered = {}                       # what the recorder learns of its publishers, later
    calls = []

    def sample_qos():
        calls.append(time.monotonic())
        return discovered.get("/sma/sample")   # None: not discovered: no profile

    bag = tmp_path / "recorded"
    with BagWriter(bag, chunk_seconds=0.5) as w:
        w.add_topic("/sma/sample", "sma_msgs/msg/Sample", qos=sample_qos)
        w.add_topic("/sma/command", "sma_msgs/msg/DriveCommand",
                    qos={"reliability": "reliable", "depth": 10})
        assert calls == [] and w.offered_qos("/sma/sample") is None
        discovered["/sma/sample"] = [DRIVER_QOS]          # the publisher matched
        for k in range(600):
            w.write("/sma/sample", T0 + k * 2_000_000, _sample_raw(store, k, T0 + k * 2_000_000),
                    publish_time_ns=T0 + k * 2_000_000 - 50_000)
        discovered["/sma/sample"] = [{"reliability": "best_effort"}]   # later changes: ignored
    assert len(calls) == 1, "the QoS is asked for once, at the first message"

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == "jazzy" and meta["version"] == 9
    assert meta["starting_time"]["nanoseconds_since_epoch"] == T0
    assert meta["duration"]["nanoseconds"] == 599 * 2_000_000
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    sq = topics["/sma/sample"]["topic_metadata"]["offered_qos_profiles"]
    assert [(q["reliability"], q["durability"], q["depth"]) for q in sq] == \
        [("reliable", "transient_local", 5000)]
    assert topics["/sma/command"]["message_count"] == 0

    sample_hash = store.hash_rihs01("sma_msgs/msg/Sample")
    rosidl = _rosidl_hash("sma_msgs/msg/Sample")
    if rosidl is not None:
        assert sample_hash == rosidl, "rosbags' RIHS01 must be rosidl's"

    with Reader(bag) as r:
        assert r.ros_distro == "jazzy"
        conns = {c.topic: c for c in r.connections}
        assert conns["/sma/sample"].digest == sample_hash
        q = conns["/sma/sample"].ext.offered_qos_profiles
        assert [(x.reliability.name, x.durability.name, x.depth) for x in q] == \
            [("RELIABLE", "TRANSIENT_LOCAL", 5000)]
        assert sum(1 for _ in r.messages()) == 600
        assert r.start_time == T0

    header, channels, schemas, metadata, decoded = _mcap_view(bag)
    assert header.profile == "ros2"
    assert metadata["rosbag2"] == {"ROS_DISTRO": "jazzy"}
    ch = channels["/sma/sample"]
    assert ch.message_encoding == "cdr"
    assert ch.metadata["topic_type_hash"] == sample_hash
    assert schemas["/sma/sample"].name == "sma_msgs/msg/Sample"
    assert schemas["/sma/sample"].encoding == "ros2msg"
    mq = yaml.safe_load(ch.metadata["offered_qos_profiles"])
    assert mq == sq, "the channel's QoS is the metadata.yaml's"
    assert channels["/sma/command"].metadata["topic_type_hash"] == \
        store.hash_rihs01("sma_msgs/msg/DriveCommand")
    # mcap_ros2 decodes with the stored definition (its own CDR reader, not rosbags')
    assert [d.sequence for _, _, _, d in decoded] == list(range(600))
    assert decoded[7][3].theta == pytest.approx(7e-3, abs=0)
    assert decoded[7][3].header.frame_id == "sma_shaft"
    assert decoded[7][1] == T0 + 7 * 2_000_000 and decoded[7][2] == T0 + 7 * 2_000_000 - 50_000
    assert read_bag(bag).meta["t0_ns"] == T0


def test_topic_without_publisher_gets_the_fallback_qos_at_close(tmp_path):
    """A topic that never got a message: its provider is asked at close (a recorder
    falls back to the contract's offered QoS there)."""
    bag = tmp_path / "idle"
    with BagWriter(bag) as w:
        w.add_topic("/sma/command", "sma_msgs/msg/DriveCommand",
                    qos=lambda: {"reliability": "reliable", "durability": "volatile", "depth": 10})
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    (topic,) = meta["topics_with_message_count"]
    assert topic["topic_metadata"]["offered_qos_profiles"][0]["depth"] == 10
    # no message: the bag starts when it was opened, a real time, not the epoch
    assert abs(meta["starting_time"]["nanoseconds_since_epoch"] - time.time_ns()) < 120e9


def test_write_bag_real_start_time_and_driver_qos(tmp_path):
    from rosbags.rosbag2 import Reader
    t = 3.0 + np.arange(50) * 0.002              # a CSV's time need not start at 0
    rec = Record(t, {"u": np.zeros(50), "theta": np.arange(50) * 1e-3})
    before = time.time_ns()
    bag = write_bag(rec, tmp_path / "from_csv")
    after = time.time_ns()
    with Reader(bag) as r:
        assert r.ros_distro == "jazzy"
        start = r.start_time
        assert before <= start <= after, "a record without t0_ns starts when written"
        (conn,) = r.connections
        (q,) = conn.ext.offered_qos_profiles
        assert (q.reliability.name, q.durability.name, q.depth) == \
            ("RELIABLE", "TRANSIENT_LOCAL", 5000), "what a driver offers"
        assert conn.digest == smabag.suite_typestore().hash_rihs01("sma_msgs/msg/Sample")
    back = read_bag(bag)
    assert np.allclose(back.t, t - t[0], atol=1e-9, rtol=0)
    header, channels, _, metadata, decoded = _mcap_view(bag)
    assert metadata["rosbag2"]["ROS_DISTRO"] == "jazzy"
    assert channels["/sma/sample"].metadata["topic_type_hash"] == conn.digest
    assert decoded[0][3].header.stamp.sec * 10**9 + decoded[0][3].header.stamp.nanosec == \
        decoded[0][1] == start
    # a record that knows its time (a bag read back) keeps it
    again = write_bag(read_bag(write_bag(rec, tmp_path / "dated", t0_ns=T0)), tmp_path / "again")
    with Reader(again) as r2:
        assert r2.start_time == T0 + 3_000_000_000   # its first stamp (t = 3 s)


def test_sqlite3_bag_names_jazzy_too(tmp_path):
    from rosbags.rosbag2 import Reader
    rec = Record(np.arange(20) * 0.002, {"u": np.zeros(20), "theta": np.ones(20)})
    bag = write_bag(rec, tmp_path / "db", storage="sqlite3", t0_ns=T0)
    with Reader(bag) as r:
        assert r.ros_distro == "jazzy"
        (q,) = r.connections[0].ext.offered_qos_profiles
        assert q.durability.name == "TRANSIENT_LOCAL"
    (db3,) = bag.glob("*.db3")
    db = sqlite3.connect(db3)
    try:
        assert db.execute("SELECT ros_distro FROM schema").fetchone()[0] == "jazzy"
        stored = yaml.safe_load(db.execute("SELECT metadata FROM metadata").fetchone()[0])
        assert stored["ros_distro"] == "jazzy" and stored["message_count"] == 20
    finally:
        db.close()
    assert len(read_bag(bag)) == 20


def test_bad_qos_is_refused_when_the_topic_is_added(tmp_path):
    with BagWriter(tmp_path / "bad") as w:
        with pytest.raises(ValueError, match="reliability 'sometimes'"):
            w.add_topic("/sma/sample", "sma_msgs/msg/Sample", qos={"reliability": "sometimes"})
        with pytest.raises(ValueError, match="unknown QoS key"):
            w.add_topic("/sma/sample", "sma_msgs/msg/Sample", qos={"reliabilty": "reliable"})


def test_qos_profile_durations_as_rosbag2_stores_them():
    p = smabag.qos_profile({"deadline": smabag.DURATION_INFINITE_NS, "lifespan": 1_500_000_000})
    assert p["deadline"] == {"sec": 9223372036, "nsec": 854775807}     # RMW_DURATION_INFINITE
    assert p["lifespan"] == {"sec": 1, "nsec": 500_000_000}
    assert p["liveliness_lease_duration"] == {"sec": 0, "nsec": 0}      # unspecified
    assert list(p) == ["history", "depth", "reliability", "durability", "deadline", "lifespan",
                       "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"]
