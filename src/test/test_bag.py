"""rosbag2 bags into Records, and the raw-CDR BagWriter (no DDS).

The "stock" bags here are written by other code than the suite's: an MCAP
written by the ``mcap_ros2`` library (its own CDR serializer, rosbag2-style
concatenated message definition, a Jazzy metadata.yaml), and sqlite3 bags,
with and without stored definitions.
"""

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sma_core import bag as smabag
from sma_core.bag import BagWriter, bag_message_counts, read_bag, write_bag
from sma_core.record import Record, RecordError, RecordWarning, load_record, read_csv, write_csv

REPO = Path(__file__).resolve().parents[2]
SAMPLE_MSG = (REPO / "sma_msgs" / "msg" / "Sample.msg").read_text()
SEP = "=" * 80 + "\n"
# rosbag2's form of a message definition: the type's .msg, then each dependency.
STOCK_DEFINITION = (SAMPLE_MSG + "\n" + SEP + "MSG: std_msgs/Header\n"
                    "builtin_interfaces/Time stamp\nstring frame_id\n" + SEP
                    + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n")
T0 = 1_700_000_000_000_000_000


def _sample_dict(k, ns, torque=math.nan, cut=False):
    """A Sample as a dict; ``cut``: the drive cut by a safety bit (contract: u NaN, 0 A)."""
    return {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": "sma_shaft"},
            "sequence": k, "theta": 1e-3 * k, "torque": torque, "temperature_a": 30.0 + 1e-3 * k,
            "temperature_b": 31.0, "current_a": 0.0 if cut else 0.45,
            "current_b": 0.0 if cut else 0.35, "u": math.nan if cut else 0.5,
            "u_requested": 0.5, "safety": 1 if cut else 0}


def _sample_with(seq, ns, torque, cut, safety):
    d = _sample_dict(seq, ns, torque, cut)
    if safety is not None:
        d["safety"] = safety
    return d


def _jazzy_metadata(path, n, storage="mcap", file_name=None, digest=""):
    qos = textwrap.indent(textwrap.dedent("""\
        - history: keep_last
          depth: 1000
          reliability: reliable
          durability: volatile
          deadline:
            sec: 9223372036
            nsec: 854775807
          lifespan:
            sec: 9223372036
            nsec: 854775807
          liveliness: automatic
          liveliness_lease_duration:
            sec: 9223372036
            nsec: 854775807
          avoid_ros_namespace_conventions: false"""), " " * 10)
    dur = (n - 1) * 2_000_000
    (path / "metadata.yaml").write_text(f"""rosbag2_bagfile_information:
  version: 9
  storage_identifier: {storage}
  duration:
    nanoseconds: {dur}
  starting_time:
    nanoseconds_since_epoch: {T0}
  message_count: {n}
  topics_with_message_count:
    - topic_metadata:
        name: /sma/sample
        type: sma_msgs/msg/Sample
        serialization_format: cdr
        offered_qos_profiles:
{qos}
        type_description_hash: {digest}
      message_count: {n}
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - {file_name}
  files:
    - path: {file_name}
      starting_time:
        nanoseconds_since_epoch: {T0}
      duration:
        nanoseconds: {dur}
      message_count: {n}
  custom_data: ~
  ros_distro: jazzy
""")


QOS_YAML = textwrap.dedent("""\
    - history: keep_last
      depth: 1000
      reliability: reliable
      durability: volatile
      deadline:
        sec: 9223372036
        nsec: 854775807
      lifespan:
        sec: 9223372036
        nsec: 854775807
      liveliness: automatic
      liveliness_lease_duration:
        sec: 9223372036
        nsec: 854775807
      avoid_ros_namespace_conventions: false""")


def _stock_mcap_bag(tmp_path, n=300, torque=lambda k: math.nan, stamps=None, seqs=None,
                    rosbag2_channels=True, cut=lambda k: False, safety=None):
    """A bag as Jazzy's ``ros2 bag record`` writes it (rosbag2_channels: channel
    metadata with QoS and type hash, as rosbag2_storage_mcap does), or an MCAP
    of another tool (mcap_ros2's writer: no channel metadata) with a metadata.yaml."""
    from mcap.writer import Writer as McapWriter
    from mcap_ros2._dynamic import serialize_dynamic
    bag = tmp_path / "stock_bag"
    bag.mkdir()
    name = "stock_bag_0.mcap"
    digest = smabag.suite_typestore().hash_rihs01("sma_msgs/msg/Sample")
    encode = serialize_dynamic("sma_msgs/msg/Sample", STOCK_DEFINITION)["sma_msgs/msg/Sample"]
    with open(bag / name, "wb") as f:
        w = McapWriter(f)
        w.start(profile="ros2", library="rosbag2 (test double)")
        sid = w.register_schema("sma_msgs/msg/Sample", "ros2msg", STOCK_DEFINITION.encode())
        meta = ({"offered_qos_profiles": QOS_YAML, "topic_type_hash": digest}
                if rosbag2_channels else {})
        cid = w.register_channel("/sma/sample", "cdr", sid, meta)
        for k in range(n):
            ns = T0 + k * 2_000_000 if stamps is None else stamps[k]
            seq = k if seqs is None else seqs[k]
            w.add_message(cid, log_time=T0 + k * 2_000_000 + 150_000, publish_time=ns, sequence=k,
                          data=encode(_sample_with(seq, ns, torque(k), cut(k), safety)))
        w.finish()
    _jazzy_metadata(bag, n, file_name=name, digest=digest)
    return bag


def test_stock_mcap_bag_loads(tmp_path):
    bag = _stock_mcap_bag(tmp_path)
    rec = read_bag(bag)
    assert len(rec) == 300
    assert set(rec.channel_names) == {"u", "i_a", "i_b", "theta", "T_a", "T_b"}
    assert not rec.has("torque"), "a channel NaN in every sample is absent"
    assert rec.meta["absent_channels"] == ["torque"]
    assert np.array_equal(rec["theta"], 1e-3 * np.arange(300))
    assert np.array_equal(rec["i_a"], np.full(300, 0.45))
    assert rec.t[0] == 0.0 and rec.meta["t0_ns"] == T0
    assert rec.sample_period == pytest.approx(0.002)
    assert np.allclose(rec["t_log"] - rec.t, 150e-6)
    assert rec.meta["lost_samples"] == 0 and rec.meta["finalised"]
    assert isinstance(load_record(bag), Record)


def test_mcap_of_another_tool_with_metadata_yaml_loads(tmp_path):
    bag = _stock_mcap_bag(tmp_path, n=120, rosbag2_channels=False)
    rec = read_bag(bag)
    assert len(rec) == 120 and np.array_equal(rec["sequence"], np.arange(120))


def test_stock_mcap_file_alone_loads_without_warning(tmp_path, recwarn):
    bag = _stock_mcap_bag(tmp_path, n=50)
    rec = read_bag(bag / "stock_bag_0.mcap")
    assert len(rec) == 50
    assert not [w for w in recwarn if issubclass(w.category, RecordWarning)]


def test_partial_nan_channel_is_an_error_with_its_sample(tmp_path):
    bag = _stock_mcap_bag(tmp_path, torque=lambda k: math.nan if k == 123 else 0.01)
    with pytest.raises(RecordError) as err:
        read_bag(bag)
    assert (err.value.file, err.value.index, err.value.column) == (str(bag), 123, "torque")


def test_drive_cut_leaves_currents_as_input(tmp_path):
    """Contract: u is NaN while a safety bit cuts the drive (currents 0 A)."""
    bag = _stock_mcap_bag(tmp_path, n=200, cut=lambda k: k < 40 or 120 <= k < 130)
    rec = read_bag(bag)
    assert len(rec) == 200, "no sample dropped"
    assert not rec.has("u") and rec.has("i_a") and rec.has("i_b")
    assert np.isnan(rec["u_applied"][:40]).all() and np.all(rec["u_applied"][40:120] == 0.5)
    assert np.all(rec["i_a"][:40] == 0.0) and np.all(rec["i_a"][40:120] == 0.45)
    assert "currents" in rec.inputs() and "drive was cut" in rec.meta["notes"][0]
    (tmp_path / "b").mkdir()
    bad = _stock_mcap_bag(tmp_path / "b", n=100, cut=lambda k: k == 50, safety=0)
    with pytest.raises(RecordError) as err:
        read_bag(bad)
    assert (err.value.index, err.value.column) == (50, "u")


def test_stamps_backwards_and_sequence_gaps(tmp_path):
    stamps = [T0 + k * 2_000_000 for k in range(100)]
    stamps[60] = stamps[59] - 1
    bag = _stock_mcap_bag(tmp_path, n=100, stamps=stamps)
    with pytest.raises(RecordError) as err:
        read_bag(bag)
    assert (err.value.index, err.value.column) == (60, "t")

    seqs = list(range(100))
    seqs[50:] = [s + 3 for s in seqs[50:]]
    (tmp_path / "b").mkdir()
    bag2 = _stock_mcap_bag(tmp_path / "b", n=100, seqs=seqs)
    with pytest.warns(RecordWarning, match="3 sample"):
        rec = read_bag(bag2)
    assert rec.meta["lost_samples"] == 3 and len(rec) == 100


def test_gap_in_bag_refused_or_split(tmp_path):
    stamps = [T0 + k * 2_000_000 for k in range(100)]
    stamps[70:] = [s + 500_000_000 for s in stamps[70:]]
    bag = _stock_mcap_bag(tmp_path, n=100, stamps=stamps)
    with pytest.raises(RecordError, match="gap") as err:
        read_bag(bag)
    assert err.value.index == 70
    rec = read_bag(bag, on_gap="split")
    assert [len(s) for s in rec.segments] == [70, 30]


def test_writer_stores_raw_bytes_and_metadata(tmp_path):
    from rosbags.rosbag2 import Reader
    store = smabag.suite_typestore()
    raws = []
    Sample = store.types["sma_msgs/msg/Sample"]
    for k in range(40):
        d = _sample_dict(k, T0 + k * 2_000_000, torque=0.0)
        msg = Sample(header=store.types["std_msgs/msg/Header"](
            stamp=store.types["builtin_interfaces/msg/Time"](**d.pop("header")["stamp"]),
            frame_id="sma_shaft"), **d)
        raws.append(bytes(store.serialize_cdr(msg, "sma_msgs/msg/Sample")))
    bag = tmp_path / "written"
    with BagWriter(bag, custom_data={"who": "test"}) as w:
        w.add_topic("/sma/sample", "sma_msgs/msg/Sample",
                    qos={"history": "keep_last", "depth": 1000, "reliability": "reliable"})
        for k, raw in enumerate(raws):
            w.write("/sma/sample", T0 + k * 2_000_000 + 7, raw)
    with Reader(bag) as r:
        got = [(ts, bytes(raw)) for _, ts, raw in r.messages()]
        conn = r.connections[0]
    assert [raw for _, raw in got] == raws, "bytes must be stored exactly as received"
    assert [ts for ts, _ in got] == [T0 + k * 2_000_000 + 7 for k in range(40)]
    assert conn.msgtype == "sma_msgs/msg/Sample"
    import yaml
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == 40 and meta["custom_data"] == {"who": "test"}
    topic = meta["topics_with_message_count"][0]["topic_metadata"]
    assert topic["offered_qos_profiles"][0]["depth"] == 1000
    # The type hash must be the one ROS itself generates for sma_msgs/Sample.
    jsons = [Path(p) / "share/sma_msgs/msg/Sample.json"
             for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    jsons = [j for j in jsons if j.is_file()]
    if jsons:
        hashes = {h["type_name"]: h["hash_string"] for h in json.loads(jsons[0].read_text())["type_hashes"]}
        assert topic["type_description_hash"] == hashes["sma_msgs/msg/Sample"]
    assert topic["type_description_hash"].startswith("RIHS01_")
    rec = read_bag(bag)
    assert np.array_equal(rec["torque"], np.zeros(40))


def test_writer_refuses_an_existing_bag(tmp_path):
    (tmp_path / "exists").mkdir()
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / "exists")


def test_record_to_bag_to_record_and_csv(tmp_path):
    t = np.arange(500) * 0.002
    rec = Record(t, {"u": np.sin(t), "theta": 0.1 * t, "torque": 0.02 * t, "T_a": 30 + t,
                     "T_b": 31 + t, "i_a": 0.4 + 0.1 * np.sin(t), "i_b": 0.4 - 0.1 * np.sin(t)})
    for storage in ("mcap", "sqlite3"):
        bag = write_bag(rec, tmp_path / f"bag_{storage}", storage=storage, t0_ns=T0)
        back = read_bag(bag)
        assert back.channel_names == rec.channel_names
        assert np.allclose(back.t, rec.t, atol=1e-9, rtol=0)
        for c in rec.channel_names:
            assert np.array_equal(back[c], rec[c]), (storage, c)
    csv_path = write_csv(back, tmp_path / "from_bag.csv")
    again = read_csv(csv_path)
    assert np.array_equal(again["theta"], back["theta"]) and again.has("sequence")


def test_sqlite3_bag_without_definitions_uses_shipped_msg(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = smabag.suite_typestore()
    digest = store.hash_rihs01("sma_msgs/msg/Sample")
    src = read_bag(write_bag(Record(np.arange(20) * 0.002, {"u": np.zeros(20), "theta": np.ones(20)}),
                             tmp_path / "src", t0_ns=T0))
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / "src") as r:
        msgs = [(ts, bytes(raw)) for _, ts, raw in r.messages()]
    for name, hash_ in (("nodefs", digest), ("otherhash", "RIHS01_" + "0" * 64)):
        bag = tmp_path / name
        with Writer(bag, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
            c = w.add_connection("/sma/sample", "sma_msgs/msg/Sample", msgdef="", rihs01=hash_)
            for ts, raw in msgs:
                w.write(c, ts, raw)
        if name == "nodefs":
            rec = read_bag(bag)
            assert len(rec) == 20 and np.array_equal(rec["theta"], np.ones(20))
        else:
            with pytest.raises(RecordError, match="another version"):
                read_bag(bag)
    assert len(src) == 20


def test_bag_without_sample_topic(tmp_path):
    bag = tmp_path / "other"
    with BagWriter(bag) as w:
        w.add_topic("/sma/command", "sma_msgs/msg/DriveCommand")
    with pytest.raises(RecordError, match="no /sma/sample"):
        read_bag(bag)


KILLED_WRITER = """
import os, sys
sys.path.insert(0, {src!r})
from rosbags.rosbag2 import Reader
from sma_core.bag import BagWriter
with Reader({source!r}) as r:
    msgs = [(ts, bytes(raw)) for _, ts, raw in r.messages()]
w = BagWriter({bag!r}, chunk_seconds=1.0)
w.add_topic('/sma/sample', 'sma_msgs/msg/Sample')
for ts, raw in msgs:
    w.write('/sma/sample', ts, raw)
os._exit(0)   # as a SIGKILL: no close, no metadata.yaml, pending chunk lost
"""


def test_killed_writer_leaves_complete_chunks_readable(tmp_path):
    n = 2600                                      # 5.2 s at 500 Hz: five 1 s chunks closed
    t = np.arange(n) * 0.002
    src = write_bag(Record(t, {"u": np.zeros(n), "theta": t}), tmp_path / "src", t0_ns=T0)
    bag = tmp_path / "killed"
    code = KILLED_WRITER.format(src=str(REPO / "src"), source=str(src), bag=str(bag))
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    assert not (bag / "metadata.yaml").exists()
    with pytest.warns(RecordWarning, match="complete chunks"):
        rec = read_bag(bag)
    survived = len(rec)
    assert np.array_equal(rec["sequence"], np.arange(survived)), "survivors are an exact prefix"
    assert np.array_equal(rec["theta"], t[:survived])
    assert n - 501 <= survived < n, f"{survived} of {n} survived; at most the last 1 s chunk may be lost"
    assert bag_message_counts(bag) == {"/sma/sample": survived}


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frame_id=st.text(alphabet="abcdefghij_/", max_size=13),
       values=st.lists(st.tuples(st.floats(allow_nan=False, allow_infinity=False, width=64),
                                 st.floats(), st.integers(0, 255)), min_size=2, max_size=30),
       start=st.integers(0, 2**40))
def test_property_vectorised_decode_equals_rosbags(tmp_path_factory, frame_id, values, start):
    """Whatever the frame_id length (it moves every later field's alignment),
    the loader's values equal rosbags' own deserialization of each message."""
    from rosbags.rosbag2 import Reader
    store = smabag.suite_typestore()
    types = store.types
    bag = tmp_path_factory.mktemp("prop") / "bag"
    with BagWriter(bag, chunk_seconds=0) as w:
        w.add_topic("/sma/sample", "sma_msgs/msg/Sample")
        for k, (x, req, safety) in enumerate(values):
            ns = T0 + k * 2_000_000
            msg = types["sma_msgs/msg/Sample"](
                header=types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                    frame_id=frame_id),
                sequence=start + k, theta=x, torque=-x, temperature_a=x, temperature_b=2.0,
                current_a=0.3, current_b=0.5, u=x, u_requested=req, safety=safety)
            w.write("/sma/sample", ns, store.serialize_cdr(msg, "sma_msgs/msg/Sample"))
    rec = read_bag(bag)
    with Reader(bag) as r:
        msgs = [store.deserialize_cdr(raw, "sma_msgs/msg/Sample") for _, _, raw in r.messages()]
    assert np.array_equal(rec["theta"], [m.theta for m in msgs])
    assert np.array_equal(rec["torque"], [m.torque for m in msgs])
    assert np.array_equal(rec["u_requested"], [m.u_requested for m in msgs], equal_nan=True)
    assert np.array_equal(rec["safety"], [m.safety for m in msgs])
    assert np.array_equal(rec["sequence"], [m.sequence for m in msgs])


def test_vectorised_decode_is_taken_for_every_frame_id_length():
    store = smabag.suite_typestore()
    types = store.types
    layout = smabag._flat_layout(store, "sma_msgs/msg/Sample")
    assert layout is not None
    for n in range(13):
        raws = []
        for k in range(3):
            msg = types["sma_msgs/msg/Sample"](
                header=types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](sec=5 + k, nanosec=7), frame_id="f" * n),
                sequence=2**40 + k, theta=0.25 * k, torque=1.5, temperature_a=30.0, temperature_b=31.0,
                current_a=0.3, current_b=0.5, u=-1.0, u_requested=math.nan, safety=9)
            raws.append(bytes(store.serialize_cdr(msg, "sma_msgs/msg/Sample")))
        cols = smabag._decode_flat(raws, layout)
        assert cols is not None, n
        assert list(cols["sequence"]) == [2**40, 2**40 + 1, 2**40 + 2]
        assert list(cols["theta"]) == [0.0, 0.25, 0.5] and list(cols["safety"]) == [9, 9, 9]
        assert list(cols["sec"]) == [5, 6, 7] and math.isnan(cols["u_requested"][0])


@pytest.mark.parametrize("sim_time", [False, True])
def test_driver_restart_starts_a_new_segment(tmp_path, sim_time):
    """Sequence back to 0 (the driver restarted): a new segment, not an error;
    with a sim-time driver its stamps restart too."""
    n1, n2 = 120, 80
    stamps = [T0 + k * 2_000_000 for k in range(n1)]
    stamps += [(T0 if sim_time else T0 + 3 * 10**9) + k * 2_000_000 for k in range(n2)]
    seqs = list(range(n1)) + list(range(n2))
    rec = read_bag(_stock_mcap_bag(tmp_path, n=n1 + n2, stamps=stamps, seqs=seqs))
    assert [len(s) for s in rec.segments] == [n1, n2]
    assert rec.segments[1].note == "driver restart"
    assert rec.meta["lost_samples"] == 0 and "restarted 1 time" in rec.meta["notes"][0]
    seqs[150] = 7
    (tmp_path / "b").mkdir()
    with pytest.raises(RecordError) as err:
        read_bag(_stock_mcap_bag(tmp_path / "b", n=n1 + n2, stamps=stamps, seqs=seqs))
    assert err.value.index in (150, 151)


def test_a_restart_matched_late_is_a_new_segment_with_its_first_samples_lost(tmp_path):
    """The recorder matched the restarted driver at its sample 70: a new run, 70 samples lost."""
    n1, n2 = 120, 80
    stamps = [T0 + k * 2_000_000 for k in range(n1)]
    stamps += [T0 + 3 * 10**9 + k * 2_000_000 for k in range(n2)]
    seqs = list(range(n1)) + list(range(70, 70 + n2))
    with pytest.warns(RecordWarning, match="70 sample"):
        rec = read_bag(_stock_mcap_bag(tmp_path, n=n1 + n2, stamps=stamps, seqs=seqs))
    assert [len(s) for s in rec.segments] == [n1, n2]
    assert rec.meta["lost_samples"] == 70
