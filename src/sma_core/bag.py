"""rosbag2 directories of the suite's topics: read into a Record, write raw CDR.

ROS-free: uses the pure-Python ``rosbags`` library (and ``mcap`` to recover a
bag whose writer was killed), never rclpy.

Reading (:func:`read_bag`) works on bags written by the suite's recorder and on
bags of a stock ``ros2 bag record /sma/sample /sma/command`` (MCAP or sqlite3).
Message definitions come from the bag itself when it stores them (MCAP schemas,
the ``message_definitions`` table of sqlite3 bags from Iron on); otherwise from
the shipped ``sma_msgs/msg/*.msg`` files, checked against the bag's type hash.
A bag without ``metadata.yaml`` (its writer was killed) is read from its
complete chunks, with a :class:`~sma_core.record.RecordWarning` saying so.

Writing (:class:`BagWriter`) stores the serialized CDR bytes exactly as they
were received, as ROS 2 Jazzy's rosbag2 writes a bag: metadata version 9 with
``ros_distro: jazzy``, MCAP storage through the ``mcap`` library's public
writer (profile ``ros2``, a ``rosbag2`` metadata record, each channel with its
message definition, ``topic_type_hash`` (RIHS01) and ``offered_qos_profiles``)
or sqlite3 through ``rosbags``. A topic's channel is created with its first
message, so its QoS can be the publisher's that sent it. It closes an MCAP chunk
every ``chunk_seconds`` (``mcap.writer.Writer.flush``), so a SIGKILL loses at
most that much.
"""

from __future__ import annotations

import math
import os
import sqlite3
import time
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np

from sma_core import contract
from sma_core.contract import record_columns, samples_to_record, under_namespace
from sma_core.contract.rig_message import rig_from_fields
from sma_core.records.types import ON_GAP, Record, RecordError, RecordWarning
from sma_core.rig import RigError

#: The suite's topics as they stand in a bag recorded in the root namespace.
SAMPLE_TOPIC = under_namespace(contract.SAMPLE_TOPIC)
COMMAND_TOPIC = under_namespace(contract.COMMAND_TOPIC)
SAMPLE_TYPE = contract.SAMPLE_TYPE
COMMAND_TYPE = contract.COMMAND_TYPE

#: The Sample's float fields (all but sequence and safety).
FLOAT_FIELDS = tuple(f for f in contract.FIELDS if f not in ("sequence", "safety"))

#: rosbag2 metadata version written (Jazzy writes and reads 9).
BAG_VERSION = 9


# --- message definitions ------------------------------------------------------

def msg_dirs() -> list[Path]:
    """Where the shipped ``sma_msgs/msg/*.msg`` files are looked for, in order:
    ``$SMA_MSGS_DIR``, ``share/sma_msgs/msg`` of each ``$AMENT_PREFIX_PATH``
    entry, and the source tree's ``sma_msgs/msg``."""
    out = []
    if os.environ.get("SMA_MSGS_DIR"):
        out.append(Path(os.environ["SMA_MSGS_DIR"]))
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        out.append(Path(prefix) / "share" / "sma_msgs" / "msg")
    out.append(Path(__file__).resolve().parents[2] / "sma_msgs" / "msg")
    return out


def shipped_definition(msgtype: str) -> str:
    """The ``.msg`` text of ``sma_msgs/msg/<Name>``; FileNotFoundError naming where it looked."""
    pkg, _, name = msgtype.split("/")
    if pkg != "sma_msgs":
        raise KeyError(f"{msgtype} is not an sma_msgs type")
    for d in msg_dirs():
        f = d / f"{name}.msg"
        if f.is_file():
            return f.read_text(encoding="utf-8")
    raise FileNotFoundError(f"no {name}.msg for {msgtype} in " + ", ".join(map(str, msg_dirs()))
                            + " (set SMA_MSGS_DIR to the sma_msgs/msg directory)")


def suite_typestore():
    """A rosbags typestore of ROS 2 Jazzy's types plus the shipped sma_msgs."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for d in msg_dirs():
        if d.is_dir():
            for f in sorted(d.glob("*.msg")):
                name = f"sma_msgs/msg/{f.stem}"
                if name not in types:
                    types.update(get_types_from_msg(f.read_text(encoding="utf-8"), name))
    store.register(types)
    return store


def _types_from_definition(fmt: str, text: str, msgtype: str) -> dict:
    from rosbags.typesys import get_types_from_idl, get_types_from_msg
    if fmt == "msg":
        return dict(get_types_from_msg(text, msgtype))
    sep = "=" * 80 + "\n"
    types = {}
    parts = text.split(sep)[1:] if text.startswith(f"{sep}IDL: ") else [text]
    for part in parts:
        idl = part.split("\n", 1)[1] if part.startswith("IDL: ") else part
        types.update(get_types_from_idl(idl))
    return types


class _Conn(NamedTuple):
    topic: str
    msgtype: str
    fmt: str | None        # "msg", "idl" or None (no stored definition)
    msgdef: str
    digest: str


def _typestore_for(conns: list[_Conn], source: str):
    """Typestore of the bag's own definitions, shipped ones where the bag has none."""
    from rosbags.typesys import Stores, TypesysError, get_typestore
    stored: dict = {}
    for c in conns:
        if c.fmt and c.msgdef.strip():
            stored.update(_types_from_definition(c.fmt, c.msgdef, c.msgtype))
    store = suite_typestore()
    own = {k: v for k, v in stored.items()}
    try:
        store.register(own)
    except TypesysError:
        # The bag's definitions differ from this build's (another distro or
        # another version of sma_msgs): use the bag's, Jazzy's only for the rest.
        base = get_typestore(Stores.ROS2_JAZZY)
        store = get_typestore(Stores.EMPTY)
        store.register({**{k: v for k, v in base.fielddefs.items() if k not in own}, **own})
    for c in conns:
        if c.msgtype not in store.fielddefs:
            raise RecordError(f"no definition of {c.msgtype} (topic {c.topic}) in the bag nor in "
                              "the shipped sma_msgs", file=source)
        if c.digest and c.digest.startswith("RIHS01_"):
            have = store.hash_rihs01(c.msgtype)
            if have != c.digest:
                origin = "the bag's stored definition" if c.fmt else "the shipped definition"
                raise RecordError(f"topic {c.topic}: type {c.msgtype} has hash {c.digest} in the bag "
                                  f"but {origin} hashes to {have}: the bag was recorded with "
                                  "another version of the message", file=source)
    return store


# --- sources of raw messages --------------------------------------------------

def _finalised_messages(path: Path, topics: set[str]):
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.rosbag2 import Reader, ReaderError
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, OSError) as exc:
        raise RecordError(f"not a readable rosbag2 bag: {exc}", file=path) from None
    conns = []
    for c in reader.connections:
        fmt = {MessageDefinitionFormat.MSG: "msg", MessageDefinitionFormat.IDL: "idl"}.get(
            c.msgdef.format) if c.msgdef else None
        conns.append(_Conn(c.topic, c.msgtype, fmt, c.msgdef.data if c.msgdef else "", c.digest or ""))
    wanted = [c for c in reader.connections if c.topic in topics]

    expected = {c.topic: c.msgcount for c in wanted}

    def gen():
        got = dict.fromkeys(expected, 0)
        try:
            for conn, ts, raw in reader.messages(connections=wanted):
                got[conn.topic] += 1
                yield conn.topic, ts, raw
        except ReaderError as exc:
            raise RecordError(f"bag storage damaged: {exc}", file=path) from None
        finally:
            reader.close()
        if any(got[t] < n for t, n in expected.items()):
            # rosbags matches storage channels to metadata.yaml by QoS too; a
            # bag whose two QoS descriptions differ yields nothing that way.
            raise _Reread({t: (got[t], n) for t, n in expected.items()})
    if not wanted:
        reader.close()
    return conns, gen(), {"complete": True}


class _Reread(Exception):
    """The finalised-bag path returned fewer messages than metadata.yaml counts."""


def _mcap_stream(file: Path, topics: set[str]):
    """Messages of an MCAP file read front to back, up to where it was cut."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    schemas, channels, msgs, info = {}, {}, [], {"complete": True}
    with open(file, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is not None and ch.topic in topics:
                        msgs.append((ch.topic, rec.log_time, bytes(rec.data)))
        except Exception as exc:  # a cut file can end inside any record
            info["complete"] = False
            info["truncation"] = f"{type(exc).__name__}: {exc}"
    conns = []
    for ch in channels.values():
        sc = schemas.get(ch.schema_id)
        fmt = None
        text = ""
        if sc is not None and sc.data:
            fmt = {"ros2msg": "msg", "ros2idl": "idl"}.get(sc.encoding)
            text = sc.data.decode("utf-8")
        conns.append(_Conn(ch.topic, sc.name if sc else "", fmt, text,
                           ch.metadata.get("topic_type_hash", "")))
    return conns, iter(msgs), info


def _sqlite_stream(file: Path, topics: set[str]):
    """Messages of a rosbag2 sqlite3 file whose metadata.yaml was never written."""
    try:
        db = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
        rows = db.execute("SELECT id, name, type FROM topics").fetchall()
    except sqlite3.DatabaseError as exc:
        raise RecordError(f"not a readable rosbag2 sqlite3 file: {exc}", file=file) from None
    defs = {}
    try:
        for typ, enc, text, digest in db.execute(
                "SELECT topic_type, encoding, encoded_message_definition, type_description_hash "
                "FROM message_definitions"):
            defs[typ] = ({"ros2msg": "msg", "ros2idl": "idl"}.get(enc), text or "", digest or "")
    except sqlite3.DatabaseError:
        pass
    conns = [_Conn(name, typ, *defs.get(typ, (None, "", ""))) for _, name, typ in rows]
    ids = {tid: name for tid, name, _ in rows if name in topics}

    def gen():
        try:
            q = ("SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN "
                 f"({','.join('?' * len(ids))}) ORDER BY timestamp")
            for tid, ts, data in db.execute(q, list(ids)):
                yield ids[tid], ts, bytes(data)
        finally:
            db.close()
    return conns, gen(), {"complete": True}


def _open_bag(path: Path, topics: set[str]):
    if path.is_file():
        if path.suffix == ".mcap":
            return _mcap_stream(path, topics)
        if path.suffix == ".db3":
            return _sqlite_stream(path, topics)
        raise RecordError("not a bag (.mcap or .db3 file, or a bag directory)", file=path)
    if not path.is_dir():
        raise RecordError("no such bag", file=path)
    if (path / "metadata.yaml").exists():
        return _finalised_messages(path, topics)
    files = sorted(path.glob("*.mcap")) + sorted(path.glob("*.db3"))
    if not files:
        raise RecordError("not a bag: no metadata.yaml, .mcap or .db3 file", file=path)
    if len(files) > 1:
        raise RecordError(f"unfinalised bag with several storage files {[f.name for f in files]}; "
                          "read them one by one", file=path)
    return _open_bag(files[0], topics)


# --- reading ------------------------------------------------------------------

_PRIMITIVES = {"bool": "u1", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1",
               "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4",
               "int64": "i8", "uint64": "u8", "float32": "f4", "float64": "f8"}
_CHUNK = 65536


def _flat_layout(store, msgtype: str):
    """(header first, [(field, numpy type)]) when ``msgtype`` is a std_msgs/Header
    followed by primitive scalars only (as sma_msgs/Sample), else None."""
    fields = store.fielddefs[msgtype][1]
    if not fields or fields[0][1] != (2, "std_msgs/msg/Header"):
        return None
    out = []
    for name, (node, spec) in fields[1:]:
        if int(node) != 1 or spec[0] not in _PRIMITIVES:
            return None
        out.append((name, _PRIMITIVES[spec[0]]))
    return out


def _decode_flat(raws: list[bytes], layout) -> dict[str, np.ndarray] | None:
    """Decode equal-length little-endian CDR messages of a flat layout in one go.

    CDR (XCDR1): 4-byte encapsulation, then Header.stamp (int32 sec, uint32
    nanosec), frame_id (uint32 length incl. NUL, bytes), then each scalar
    aligned to its size relative to the end of the encapsulation. None when
    the messages do not all share one length, endianness and frame_id length."""
    first = raws[0]
    size = len(first)
    if size < 16 or first[1] != 0x01 or any(len(r) != size for r in raws):
        return None
    buf = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), size)
    if np.any(buf[:, 1] != 0x01):
        return None
    strlen = buf[:, 12:16].copy().view("<u4").ravel()
    if np.any(strlen != strlen[0]):
        return None
    out = {"sec": buf[:, 4:8].copy().view("<i4").ravel(),
           "nanosec": buf[:, 8:12].copy().view("<u4").ravel()}
    pos = 16 + int(strlen[0]) - 4                 # offset relative to the payload
    for name, code in layout:
        width = int(code[1])
        pos = (pos + width - 1) // width * width
        start = 4 + pos
        if start + width > size:
            return None
        out[name] = buf[:, start:start + width].copy().view("<" + code).ravel()
        pos += width
    if 4 + pos > size or size - (4 + pos) > 3:    # trailing bytes beyond CDR padding
        return None
    return out


def _collect(messages, store, types, sample_topic, source, found=None):
    """Deserialize: (stamps ns, log times ns, Sample scalar fields, command stamps, command u).

    Samples are decoded a chunk at a time: in one vectorised pass when the
    message is a Header plus scalars (checked against rosbags' deserializer on
    each chunk's first and last message), else one by one."""
    sample_type = types[sample_topic]
    layout = _flat_layout(store, sample_type)
    scalar_names = [n for n, (node, spec) in store.fielddefs[sample_type][1][1:]
                    if int(node) == 1 and spec[0] in _PRIMITIVES]
    stamp_parts, log_parts, field_parts = [], [], {n: [] for n in scalar_names}
    cmd_t, cmd_u = [], []
    raws, logs, first_index = [], [], 0

    def deserialize(raw, typ, k):
        try:
            return store.deserialize_cdr(raw, typ)
        except Exception as exc:
            raise RecordError(f"message not deserializable as {typ}: {exc}", file=source,
                              index=k) from None

    def flush():
        nonlocal raws, logs, first_index
        if not raws:
            return
        cols = _decode_flat(raws, layout) if layout is not None else None
        if cols is not None:
            for j in (0, len(raws) - 1):
                msg = deserialize(raws[j], sample_type, first_index + j)
                if (msg.header.stamp.sec != cols["sec"][j]
                        or msg.header.stamp.nanosec != cols["nanosec"][j]
                        or any(not _same_value(getattr(msg, n), cols[n][j]) for n in scalar_names)):
                    cols = None
                    break
        if cols is None:
            msgs = [deserialize(r, sample_type, first_index + j) for j, r in enumerate(raws)]
            cols = {"sec": np.array([m.header.stamp.sec for m in msgs], dtype=np.int64),
                    "nanosec": np.array([m.header.stamp.nanosec for m in msgs], dtype=np.int64)}
            for n in scalar_names:
                cols[n] = np.array([getattr(m, n) for m in msgs])
        stamp_parts.append(cols["sec"].astype(np.int64) * 1_000_000_000
                           + cols["nanosec"].astype(np.int64))
        log_parts.append(np.asarray(logs, dtype=np.int64))
        for n in scalar_names:
            field_parts[n].append(cols[n])
        first_index += len(raws)
        raws, logs = [], []

    for k, (topic, ts, raw) in enumerate(messages):
        if topic == sample_topic:
            raws.append(bytes(raw))
            logs.append(ts)
            if len(raws) >= _CHUNK:
                flush()
        elif types[topic] == "sma_msgs/msg/Rig":
            msg = deserialize(raw, types[topic], k)
            if found is not None:   # the driver's rig (the last one announced)
                found["rig"] = _rig_of(msg, source)
        else:
            msg = deserialize(raw, types[topic], k)
            st = msg.header.stamp
            cmd_t.append(st.sec * 1_000_000_000 + st.nanosec)
            cmd_u.append(float(getattr(msg, "u", math.nan)))
    flush()
    cat = (lambda parts, dt=None: np.concatenate(parts) if parts else np.empty(0, dtype=dt))
    fields = {n: cat(v) for n, v in field_parts.items()}
    return cat(stamp_parts, np.int64), cat(log_parts, np.int64), fields, cmd_t, cmd_u


def _rig_of(msg, source: str):
    """The sma_core.rig.Rig of a recorded sma_msgs/Rig; RecordError when it is refused."""
    try:
        return rig_from_fields(msg.source, msg.keys, msg.values, f"{source} (sma/rig)")
    except RigError as error:
        raise RecordError(f"the recorded rig is refused: {error}", file=source) from None


def _same_value(a, b) -> bool:
    return (a == b) or (isinstance(a, float) and math.isnan(a) and math.isnan(float(b)))


class _Named(set):
    """The topics a reader wants: names given in full, or (``None``) a suite topic in any
    namespace (``/left/sma/sample`` answers to the contract's ``sma/sample``)."""

    def __init__(self, *pairs):
        super().__init__()
        self.pairs = pairs      # (full name or None, relative name)

    def __contains__(self, topic) -> bool:
        return any(topic == full if full else topic == "/" + rel or topic.endswith("/" + rel)
                   for full, rel in self.pairs)

    def pick(self, conns, k: int, source: str) -> str | None:
        full, rel = self.pairs[k]
        names = sorted({c.topic for c in conns if (c.topic == full if full else
                        c.topic == "/" + rel or c.topic.endswith("/" + rel))})
        if len(names) > 1:
            raise RecordError(f"the bag holds {len(names)} {rel} topics ({', '.join(names)}): "
                              "name the one to read (sample_topic=...)", file=source)
        return names[0] if names else None


def read_bag(path: str | os.PathLike, on_gap: str = "refuse", *, rig=None,
             sample_topic: str | None = None, command_topic: str | None = None) -> Record:
    """Load a rosbag2 bag (directory, or its single .mcap / .db3 file) into a Record.

    Every ``sample_topic`` message (sma_msgs/Sample) becomes one sample at its
    ``header.stamp``; ``t`` starts at 0 at the first sample (``meta["t0_ns"]``
    holds the first stamp, ns since the epoch). By default the sample and command
    topics are the contract's (``sma/sample``, ``sma/command``) in whatever
    namespace the bag recorded them (``/left/sma/sample``); a bag of two
    namespaces needs the one named. Channels: see
    ``sma_core.contract.CHANNEL_FIELDS``; a channel NaN in every message (no load cell) is
    absent, one NaN in some messages only is a :class:`RecordError` naming the
    sample. Other scalar fields (sequence, u_requested, safety, ...) and the
    bag's receive time ``t_log`` (s, same origin) are extra columns. Commands
    on ``command_topic`` go to ``meta["command"]`` (``t``, ``u`` arrays).
    ``u`` NaN only where a safety bit is set (the drive cut, per
    docs/driver-contract.md) leaves the measured currents as the input: ``u``
    moves to the extra column ``u_applied`` (noted in ``meta["notes"]``); NaN
    ``u`` with ``safety == 0`` is an error. These rules, restarts, lost samples
    and gaps are those of :func:`sma_core.contract.samples_to_record`. The rig is
    ``rig``, else the one the driver announced on ``sma/rig`` when the bag holds it.
    """
    if on_gap not in ON_GAP:
        raise ValueError(f"on_gap must be one of {ON_GAP}, got {on_gap!r}")
    path = Path(path)
    source = str(path)
    wanted = _Named((sample_topic, contract.SAMPLE_TOPIC), (command_topic, contract.COMMAND_TOPIC),
                    (None, contract.RIG_TOPIC))
    conns, messages, info = _open_bag(path, wanted)
    sample_topic = wanted.pick(conns, 0, source)
    if sample_topic is None:
        topics = sorted({c.topic for c in conns})
        raise RecordError(f"no {wanted.pairs[0][0] or SAMPLE_TOPIC} topic in the bag, in any "
                          f"namespace (it has {topics})", file=source)
    command_topic = wanted.pick(conns, 1, source)
    rig_topic = wanted.pick(conns, 2, source) if rig is None else None
    chosen = {t for t in (sample_topic, command_topic, rig_topic) if t}
    needed = [c for c in conns if c.topic in chosen]
    store = _typestore_for(needed, source)
    types = {c.topic: c.msgtype for c in needed}
    sample_type = types[sample_topic]
    messages = ((t, ts, raw) for t, ts, raw in messages if t in chosen)
    found = {}

    try:
        stamps, log_ns, fields, cmd_t, cmd_u = _collect(messages, store, types, sample_topic,
                                                        source, found)
    except _Reread as short:
        files = sorted(path.glob("*.mcap")) if path.is_dir() else []
        if len(files) != 1:
            raise RecordError(f"read fewer messages than metadata.yaml counts (got, expected): "
                              f"{short.args[0]}", file=source) from None
        conns, messages, info = _mcap_stream(files[0], chosen)
        stamps, log_ns, fields, cmd_t, cmd_u = _collect(messages, store, types, sample_topic,
                                                        source, found)
    if rig is None and "rig" in found:
        rig = found["rig"]
    if not info["complete"]:
        warnings.warn(f"{source}: bag storage ends mid-record (its writer was killed?); read "
                      f"{len(stamps)} samples from its complete chunks", RecordWarning, stacklevel=2)
    if len(stamps) < 2:
        raise RecordError(f"{len(stamps)} message(s) on {sample_topic}: a record needs at least 2",
                          file=source)
    t0 = int(stamps[0])
    meta = {"format": "rosbag2", "complete": info["complete"],
            "finalised": path.is_dir() and (path / "metadata.yaml").exists(),
            "sample_type": sample_type, "command": {
                "t": (np.asarray(cmd_t, dtype=np.int64) - t0) * 1e-9 if cmd_t else np.empty(0),
                "u": np.asarray(cmd_u, dtype=np.float64)}}
    if "truncation" in info:
        meta["truncation"] = info["truncation"]
    return samples_to_record({"stamp_ns": stamps, **fields}, source=source, on_gap=on_gap,
                             rig=rig, log_ns=log_ns, meta=meta)


def bag_message_counts(path: str | os.PathLike) -> dict[str, int]:
    """Messages per topic actually readable in a bag (finalised or not)."""
    path = Path(path)
    if path.is_dir() and (path / "metadata.yaml").exists():
        from rosbags.rosbag2 import Reader
        counts: dict[str, int] = {}
        with Reader(path) as reader:
            for conn, _, _ in reader.messages():
                counts[conn.topic] = counts.get(conn.topic, 0) + 1
        return counts
    conns, msgs, _ = _open_bag(path, _AllTopics())
    counts = {}
    for topic, _, _ in msgs:
        counts[topic] = counts.get(topic, 0) + 1
    return counts


def bag_messages(path: str | os.PathLike, topic):
    """(topic, message) of a finalised bag's messages on the topics ``topic(name)`` accepts,
    deserialised with :func:`suite_typestore` (its standard and sma_msgs types), in the
    bag's order."""
    from rosbags.rosbag2 import Reader
    store = suite_typestore()
    with Reader(Path(path)) as reader:
        conns = [c for c in reader.connections if topic(c.topic)]
        for conn, _, raw in reader.messages(connections=conns):
            yield conn.topic, store.deserialize_cdr(raw, conn.msgtype)


class _AllTopics(set):
    def __contains__(self, item) -> bool:
        return True


# --- writing ------------------------------------------------------------------

#: The ROS 2 distribution the written bags name (metadata.yaml's ``ros_distro``, the
#: MCAP ``rosbag2`` metadata record's ``ROS_DISTRO``), as Jazzy's rosbag2 writes them.
ROS_DISTRO = "jazzy"
#: rmw's RMW_DURATION_INFINITE (ns) and the names of each QoS policy's values (rmw's
#: ``rmw_qos_*_policy_to_str``), as rosbag2 metadata version 9 stores them.
DURATION_INFINITE_NS = 2**63 - 1
QOS_POLICIES: dict[str, tuple[str, ...]] = {
    "history": ("keep_last", "keep_all", "system_default", "unknown"),
    "reliability": ("reliable", "best_effort", "system_default", "best_available", "unknown"),
    "durability": ("transient_local", "volatile", "system_default", "best_available", "unknown"),
    "liveliness": ("automatic", "manual_by_topic", "system_default", "best_available", "unknown"),
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")
_QOS_KEYS = ("history", "depth", "reliability", "durability", "liveliness", *_DURATIONS,
             "avoid_ros_namespace_conventions")


def _duration(name: str, v) -> dict[str, int]:
    """A QoS duration as rosbag2 stores it: ``{"sec", "nsec"}``; from ns, a mapping, or None
    (unspecified: 0, 0)."""
    if v is None:
        return {"sec": 0, "nsec": 0}
    if isinstance(v, Mapping):
        sec, nsec = int(v["sec"]), int(v["nsec"])
    else:
        ns = int(v)
        if ns < 0:
            raise ValueError(f"QoS {name} must be >= 0 ns, got {ns}")
        sec, nsec = divmod(ns, 1_000_000_000)
    if sec < 0 or not 0 <= nsec < 1_000_000_000:
        raise ValueError(f"QoS {name} = {v!r} is not a duration (sec >= 0, 0 <= nsec < 1e9)")
    return {"sec": sec, "nsec": nsec}


def qos_profile(q) -> dict:
    """One offered QoS profile in the form rosbag2 metadata version 9 stores (Jazzy):
    ``history``, ``depth``, ``reliability``, ``durability``, ``deadline``, ``lifespan``,
    ``liveliness``, ``liveliness_lease_duration`` (``{"sec", "nsec"}``) and
    ``avoid_ros_namespace_conventions``.

    ``q``: a mapping of rclpy's policy names (``{"reliability": "reliable", "durability":
    "transient_local", "depth": 5000}``; durations in ns or as ``{"sec", "nsec"}``; missing
    policies take rclpy's defaults, durations unspecified) or an object with ``as_dict()``
    (``sma_core.contract.Qos``). ValueError naming an unknown key or value."""
    d = dict(q.as_dict() if hasattr(q, "as_dict") else q)
    unknown = set(d) - set(_QOS_KEYS)
    if unknown:
        raise ValueError(f"unknown QoS key(s) {sorted(unknown)}; known: {list(_QOS_KEYS)}")
    out: dict = {}
    defaults = {"history": "keep_last", "reliability": "reliable", "durability": "volatile",
                "liveliness": "system_default"}
    for key in ("history", "reliability", "durability", "liveliness"):
        value = str(d.get(key, defaults[key])).lower()
        if value not in QOS_POLICIES[key]:
            raise ValueError(f"QoS {key} {value!r} is not one of {', '.join(QOS_POLICIES[key])}")
        out[key] = value
    depth = int(d.get("depth", 10))
    if depth < 0:
        raise ValueError(f"QoS depth must be >= 0, got {depth}")
    ordered = {"history": out["history"], "depth": depth, "reliability": out["reliability"],
               "durability": out["durability"], "deadline": _duration("deadline", d.get("deadline")),
               "lifespan": _duration("lifespan", d.get("lifespan")),
               "liveliness": out["liveliness"],
               "liveliness_lease_duration": _duration("liveliness_lease_duration",
                                                      d.get("liveliness_lease_duration")),
               "avoid_ros_namespace_conventions": bool(d.get("avoid_ros_namespace_conventions",
                                                             False))}
    return ordered


def qos_profiles(qos) -> list[dict]:
    """:func:`qos_profile` of one profile or of each of a list (None: no profile)."""
    if qos is None:
        return []
    if isinstance(qos, Mapping) or hasattr(qos, "as_dict"):
        return [qos_profile(qos)]
    return [qos_profile(q) for q in qos]


def qos_from_dict(d: Mapping | None):
    """A rosbags ``Qos`` of one profile (see :func:`qos_profile`)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    p = qos_profile(d or {})

    def member(enum, name):
        return enum.__members__.get(name.upper(), enum.UNKNOWN)

    def time(v):
        return QosTime(v["sec"], v["nsec"])
    return Qos(member(QosHistory, p["history"]), p["depth"],
               member(QosReliability, p["reliability"]), member(QosDurability, p["durability"]),
               time(p["deadline"]), time(p["lifespan"]), member(QosLiveliness, p["liveliness"]),
               time(p["liveliness_lease_duration"]), p["avoid_ros_namespace_conventions"])


def _yaml(obj) -> str:
    import yaml
    return yaml.safe_dump(obj, sort_keys=False, default_flow_style=False)


class _Topic:
    """A topic of a bag being written; its channel is created on its first message."""

    def __init__(self, name: str, msgtype: str, msgdef: str, rihs01: str, qos):
        self.name, self.msgtype, self.msgdef, self.rihs01 = name, msgtype, msgdef, rihs01
        self.qos_source = qos
        self.qos: list[dict] | None = None   # fixed when the channel is created
        self.channel = None
        self.count = 0

    def resolve_qos(self) -> list[dict]:
        src = self.qos_source
        self.qos = qos_profiles(src() if callable(src) else src)
        return self.qos


class _McapStorage:
    """The MCAP file of a bag, written with the ``mcap`` library's public Writer as
    Jazzy's rosbag2 MCAP plugin writes it: profile ``ros2``, uncompressed chunks, a
    ``rosbag2`` metadata record with ``ROS_DISTRO``, one schema per type (``ros2msg``)
    and one channel per topic whose metadata holds ``offered_qos_profiles`` (YAML)
    and ``topic_type_hash`` (RIHS01)."""

    identifier = "mcap"

    def __init__(self, path: Path):
        from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer
        path.mkdir(mode=0o755, parents=True)
        self.file = path / f"{path.name}.mcap"
        self._fh = open(self.file, "xb")
        self._w = Writer(self._fh, compression=CompressionType.NONE)
        self._w.start(profile="ros2", library=f"sma_core.bag, {LIBRARY_IDENTIFIER}")
        self._w.add_metadata("rosbag2", {"ROS_DISTRO": ROS_DISTRO})
        self._schemas: dict[str, int] = {}

    def add_channel(self, topic: _Topic) -> int:
        fmt = "ros2idl" if topic.msgdef.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
        sid = self._schemas.get(topic.msgtype)
        if sid is None:
            sid = self._schemas[topic.msgtype] = self._w.register_schema(
                topic.msgtype, fmt, topic.msgdef.encode("utf-8"))
        return self._w.register_channel(topic.name, "cdr", sid, {
            "offered_qos_profiles": _yaml(topic.qos).strip() if topic.qos else "",
            "topic_type_hash": topic.rihs01})

    def write(self, channel: int, log_ns: int, data, publish_ns: int, sequence: int) -> None:
        self._w.add_message(channel, log_ns, bytes(data), publish_ns, sequence)

    def flush(self) -> None:
        self._w.flush()

    def close(self, metadata: dict) -> None:
        self._w.finish()
        self._fh.close()


class _Sqlite3Storage:
    """A rosbag2 sqlite3 file, written by ``rosbags`` (public API), then given this
    bag's ``ros_distro`` and metadata in its ``schema`` and ``metadata`` tables."""

    identifier = "sqlite3"

    def __init__(self, path: Path):
        from rosbags.rosbag2 import StoragePlugin, Writer
        self._w = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.SQLITE3)
        self._w.open()
        self.file = path / f"{path.name}.db3"
        self._conns: list = []

    def add_channel(self, topic: _Topic) -> int:
        self._conns.append(self._w.add_connection(
            topic.name, topic.msgtype, msgdef=topic.msgdef, rihs01=topic.rihs01,
            offered_qos_profiles=[qos_from_dict(q) for q in topic.qos]))
        return len(self._conns) - 1

    def write(self, channel: int, log_ns: int, data, publish_ns: int, sequence: int) -> None:
        self._w.write(self._conns[channel], log_ns, data)

    def flush(self) -> None:
        pass

    def close(self, metadata: dict) -> None:
        self._w.close()
        db = sqlite3.connect(self.file)
        try:
            with db:
                db.execute("UPDATE schema SET ros_distro = ?", (ROS_DISTRO,))
                db.execute("UPDATE metadata SET metadata = ?",
                           (_yaml(metadata["rosbag2_bagfile_information"]).strip(),))
        finally:
            db.close()


class BagWriter:
    """A rosbag2 bag being written: raw CDR in, a finalised bag on :meth:`close`, as
    ``ros2 bag record`` of ROS 2 Jazzy writes it.

    The bag: metadata version 9 (``metadata.yaml`` with ``ros_distro: jazzy``, each
    topic's ``offered_qos_profiles`` and ``type_description_hash``), MCAP storage
    (see :class:`_McapStorage`: each channel with ``offered_qos_profiles`` and
    ``topic_type_hash``) or sqlite3. A topic's channel is created when its first
    message is written (or at :meth:`close` for a topic that got none), so its QoS
    can be the one of the publisher that sent that message: see :meth:`add_topic`.

    Parameters
    ----------
    path : the bag directory to create (must not exist).
    storage : "mcap" (default) or "sqlite3".
    chunk_seconds : MCAP only: close the pending chunk and hand it to the OS
        once it holds this much time (s) of messages; a SIGKILL then loses at
        most this much. 0: 1 MiB chunks only.
    custom_data : strings stored in metadata.yaml's ``custom_data``.

    Not thread-safe: one writer thread calls :meth:`write`.
    """

    def __init__(self, path: str | os.PathLike, *, storage: str = "mcap",
                 chunk_seconds: float = 1.0, custom_data: Mapping[str, str] | None = None,
                 version: int = BAG_VERSION):
        if storage not in ("mcap", "sqlite3"):
            raise ValueError(f"storage must be 'mcap' or 'sqlite3', got {storage!r}")
        if not chunk_seconds >= 0:
            raise ValueError(f"chunk_seconds must be >= 0, got {chunk_seconds!r}")
        if version != BAG_VERSION:
            raise ValueError(f"only rosbag2 metadata version {BAG_VERSION} (Jazzy) is written, "
                             f"not {version!r}")
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists already, not overwriting")
        self._storage = _McapStorage(self.path) if storage == "mcap" else _Sqlite3Storage(self.path)
        self._custom = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._store = None
        self._topics: dict[str, _Topic] = {}
        self.counts: dict[str, int] = {}
        self._opened_ns = time.time_ns()
        self._first_ns: int | None = None
        self._last_ns: int | None = None
        self._chunk_ns = int(chunk_seconds * 1e9)
        self._chunk_start: int | None = None
        self._closed = False

    def _typestore(self):
        if self._store is None:
            self._store = suite_typestore()
        return self._store

    def add_topic(self, topic: str, msgtype: str, *, qos=None,
                  msgdef: str | None = None, rihs01: str | None = None) -> None:
        """Add ``topic``. ``qos``: the QoS its publishers offer, stored as rosbag2 does
        for ``ros2 bag play`` (see :func:`qos_profile`): one profile, a list of them, or
        a callable returning those, called once, when the topic's first message is
        written (from the writer's thread) or at :meth:`close`; so a recorder that
        subscribed before any publisher existed stores the QoS of the publisher whose
        message came. Definition and RIHS01 hash come from the shipped sma_msgs /
        Jazzy's types unless given."""
        if topic in self._topics:
            raise ValueError(f"topic {topic} already added")
        if msgdef is None or rihs01 is None:
            store = self._typestore()
            if msgtype not in store.fielddefs:
                raise KeyError(f"unknown message type {msgtype} (topic {topic})")
            msgdef = store.generate_msgdef(msgtype, ros_version=2)[0]
            rihs01 = store.hash_rihs01(msgtype)
        if not callable(qos):
            qos_profiles(qos)   # refuse a bad profile now, not at the first message
        self._topics[topic] = _Topic(topic, msgtype, msgdef, rihs01, qos)
        self.counts[topic] = 0

    def _channel(self, t: _Topic):
        if t.channel is None:
            t.resolve_qos()
            t.channel = self._storage.add_channel(t)
        return t.channel

    def offered_qos(self, topic: str) -> list[dict] | None:
        """The QoS stored for ``topic`` (None before its channel is created)."""
        return self._topics[topic].qos

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview, *,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Store one serialized message as it is; ``timestamp_ns`` is its receive
        time (MCAP log time), ``publish_time_ns`` its send time when known."""
        t = self._topics[topic]
        ts = int(timestamp_ns)
        self._storage.write(self._channel(t), ts, data,
                            ts if publish_time_ns is None else int(publish_time_ns), int(sequence))
        t.count += 1
        self.counts[topic] += 1
        self._first_ns = ts if self._first_ns is None else min(self._first_ns, ts)
        self._last_ns = ts if self._last_ns is None else max(self._last_ns, ts)
        if self._chunk_ns:
            if self._chunk_start is None:
                self._chunk_start = ts
            elif ts - self._chunk_start >= self._chunk_ns:
                self.flush()

    def flush(self) -> None:
        """MCAP: close the pending chunk and pass the file's buffer to the OS
        (``mcap.writer.Writer.flush``)."""
        self._storage.flush()
        self._chunk_start = None

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def set_custom_data(self, key: str, value: str) -> None:
        """A string in metadata.yaml's custom_data (before :meth:`close`)."""
        if not isinstance(value, str):
            raise TypeError(f"custom_data values are strings, got {value!r}")
        self._custom[str(key)] = value

    def metadata(self) -> dict:
        """metadata.yaml's content (rosbag2 version 9, as Jazzy writes it). The starting
        time is the first message's; a bag with none starts when it was opened."""
        start = self._first_ns if self._first_ns is not None else self._opened_ns
        duration = 0 if self._first_ns is None else self._last_ns - self._first_ns
        count = self.message_count
        name = self._storage.file.name
        return {"rosbag2_bagfile_information": {
            "version": BAG_VERSION,
            "storage_identifier": self._storage.identifier,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.msgtype, "serialization_format": "cdr",
                                    "offered_qos_profiles": t.qos or [],
                                    "type_description_hash": t.rihs01},
                 "message_count": t.count} for t in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [name],
            "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": dict(self._custom) or None,
            "ros_distro": ROS_DISTRO,
        }}

    def close(self) -> None:
        """Finish the storage file and write metadata.yaml (atomically). Idempotent."""
        if self._closed:
            return
        self._closed = True
        for t in self._topics.values():
            self._channel(t)
        meta = self.metadata()
        self._storage.close(meta)
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(_yaml(meta), encoding="utf-8")
        for f in (self._storage.file, tmp):
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, self.path / "metadata.yaml")
        fd = os.open(self.path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_bag(record: Record, path: str | os.PathLike, *, storage: str = "mcap",
              t0_ns: int | None = None) -> Path:
    """Write a Record as a bag of sma_msgs/Sample on /sma/sample (e.g. to replay
    a CSV with ``ros2 bag play``). Channels the record lacks are NaN; extra
    columns named like Sample fields (sequence, u_requested, safety) and
    ``u_applied`` (u of a bag with drive cuts) are used.

    Sample k is stamped (and logged) at ``t0_ns + t[k]`` (ns since the epoch):
    ``t0_ns`` defaults to the record's own (``meta["t0_ns"]``, a bag's first stamp)
    and, for a record without one (a CSV), to the moment of writing for its first
    sample, so the bag has a real date. The topic's QoS is what a driver offers
    (``sma_core.contract.SAMPLE_WRITER_QOS``)."""
    store = suite_typestore()
    Sample = store.types[SAMPLE_TYPE]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    if t0_ns is None:
        t0_ns = record.meta.get("t0_ns")
    if t0_ns is None:
        t0_ns = time.time_ns() - int(round(float(record.t[0]) * 1e9))
    t0_ns = int(t0_ns)
    if np.any(np.diff(record.t) <= 0):
        raise RecordError("time is not increasing across the record's segments: write each piece",
                          file=path)
    n = len(record)
    col = record_columns(record)   # the Sample's fields (sma_core.contract.from_record)
    with BagWriter(path, storage=storage, chunk_seconds=0) as w:
        w.add_topic(SAMPLE_TOPIC, SAMPLE_TYPE, qos=contract.SAMPLE_WRITER_QOS)
        for k in range(n):
            ns = t0_ns + int(round(record.t[k] * 1e9))
            msg = Sample(header=Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                                       frame_id=contract.SHAFT_FRAME),
                         sequence=int(col["sequence"][k]), safety=int(col["safety"][k]),
                         **{f: float(col[f][k]) for f in FLOAT_FIELDS})
            w.write(SAMPLE_TOPIC, ns, store.serialize_cdr(msg, SAMPLE_TYPE))
    return Path(path)
