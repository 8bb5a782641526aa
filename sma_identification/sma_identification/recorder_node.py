"""Recorder node: the driver's topics to a rosbag2 bag, raw CDR, every message.

Executable ``recorder`` of sma_identification (``./sma run sma_identification
recorder``). Subscriptions are raw (``raw=True``: the serialized bytes as they
came off the wire); a writer thread stores them with :class:`sma_core.bag.BagWriter`
(MCAP, rosbag2 metadata version 9). The subscription callbacks only put
``(topic, receive time, bytes)`` on a bounded queue; when it is full the message
is counted as dropped, never waited for. Counts are logged every
``stats_period`` s and returned by ``~/stop``.

Services (sma_msgs/srv):

* ``~/start`` (StartRecording): start a bag at ``path`` ("" = a new directory in
  ``output_dir``).
* ``~/stop`` (StopRecording): drain the queue, finalise the bag, optionally
  write ``<bag>.csv`` (``write_csv``), return the counts.
* ``~/fit`` (FitRecording): diagnose a recording with
  ``sma_core.identify.api.diagnose`` (or fit a chosen model with ``api.fit``,
  ``mode: fit``) and publish the result on
  ``/sma/identification/summary`` (sma_msgs/FitSummary, transient local, so a
  late subscriber gets the last one). Answers "not available" when that
  function is not installed. Served by a second node (``recorder_fit``) spun
  in its own thread, so a long fit never stalls the subscriptions. The record
  checks run first, as in ``sma-identify``: a stuck sensor or a clock jump
  refuses the record, naming the place and the repair (``fit_on_stuck``,
  ``fit_on_jump``: the user's choice); gaps split the record into segments
  (a driver restart starts a new one).

SIGINT and SIGTERM stop the recording and finalise the bag before the process
exits. A SIGKILL leaves the bag without metadata.yaml; the chunks closed before
it (one per ``chunk_seconds``) stay readable by :func:`sma_core.bag.read_bag`.
"""

from __future__ import annotations

import collections
import datetime
import importlib
import queue
import threading
import time
import traceback
from pathlib import Path

import rclpy
import rclpy.logging
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions

from sma_core import bag as smabag
from sma_core.processes import stop_on_signals
from sma_core.record import RecordError
from sma_core.record_checks import ON_JUMP, ON_STUCK, name_repairs

#: Types of the suite's topics (other topics: "name:pkg/msg/Type" in ``topics``).
KNOWN_TYPES = {
    "/sma/sample": "sma_msgs/msg/Sample",
    "/sma/command": "sma_msgs/msg/DriveCommand",
    "/sma/controller/state": "sma_msgs/msg/ControllerState",
    "/sma/identification/summary": "sma_msgs/msg/FitSummary",
    "/sma/joint_states": "sensor_msgs/msg/JointState",
    "/sma/load_cell": "geometry_msgs/msg/WrenchStamped",
    "/sma/wire_a/temperature": "sensor_msgs/msg/Temperature",
    "/sma/wire_b/temperature": "sensor_msgs/msg/Temperature",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}

DEFAULT_TOPICS = ["/sma/sample", "/sma/command", "/sma/controller/state", "/diagnostics"]
RELIABILITY = ("auto", "reliable", "best_effort")
DURABILITY = ("auto", "transient_local", "volatile")
#: Recent /sma/sample messages (their bytes) kept to drop one delivered again: more than
#: a driver's transient-local history (sma_plant.contract.SAMPLE_HISTORY).
DEDUP_WINDOW = 20000
STORAGES = ("mcap", "sqlite3")
_STOP = object()


def _message_class(msgtype: str):
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _parse_topic(entry: str) -> tuple[str, str]:
    """``"/name"`` or ``"/name:pkg/msg/Type"`` -> (name, type)."""
    name, _, typ = entry.partition(":")
    name = name.strip()
    typ = typ.strip() or KNOWN_TYPES.get(name, "")
    if not name.startswith("/"):
        raise ValueError(f"topic {entry!r} must be an absolute name (start with '/')")
    if not typ:
        raise ValueError(f"topic {name!r} has no known type: give it as '{name}:pkg/msg/Type'")
    if typ.count("/") != 2:
        raise ValueError(f"topic {name!r}: type {typ!r} must be 'pkg/msg/Type'")
    return name, typ


class _Recording:
    """One bag being written: the writer thread, its queue and its counts."""

    def __init__(self, path: Path, topics: dict[str, str], qos: dict[str, dict], *, storage: str,
                 chunk_seconds: float, queue_size: int, logger, custom_data: dict[str, str]):
        self.path = path
        self.logger = logger
        self.writer = smabag.BagWriter(path, storage=storage, chunk_seconds=chunk_seconds,
                                       custom_data=custom_data)
        for topic, typ in topics.items():
            self.writer.add_topic(topic, typ, qos=qos.get(topic))
        self.writer_chunk_seconds = chunk_seconds if storage == "mcap" else 0.0
        self.queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self.received = {t: 0 for t in topics}
        self.dropped = {t: 0 for t in topics}
        self.sequence_gaps = 0
        self.duplicates = 0
        self.last_sequence: int | None = None
        self.newest_stamp_ns: int | None = None
        self._recent: collections.deque = collections.deque()
        self._recent_keys: set = set()
        self.max_queue = 0
        self.error: str | None = None
        self.started = time.monotonic()
        self._store = smabag.suite_typestore()
        self.thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self.thread.start()

    def offer(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Called from a subscription callback: never blocks."""
        self.received[topic] += 1
        try:
            self.queue.put_nowait((topic, stamp_ns, data))
        except queue.Full:
            self.dropped[topic] += 1

    def _run(self) -> None:
        idle = self.writer_chunk_seconds or None
        while True:
            try:
                item = self.queue.get(timeout=idle)
            except queue.Empty:
                # Nothing arrived for a chunk's time: put the pending chunk on disk.
                if self.error is None:
                    self.writer.flush()
                continue
            if item is _STOP:
                return
            if self.error is not None:
                continue
            topic, stamp_ns, data = item
            try:
                if topic == smabag.SAMPLE_TOPIC and not self._check_sample(data):
                    continue
                self.writer.write(topic, stamp_ns, data)
            except Exception as exc:  # keep draining; report once
                self.error = f"{type(exc).__name__}: {exc}"
                self.logger.error(f"bag writer failed, recording lost from here: {self.error}")
            q = self.queue.qsize()
            if q > self.max_queue:
                self.max_queue = q

    def _check_sample(self, data: bytes) -> bool:
        """Count sequence gaps; False for a sample already written (byte for byte: delivered
        again from a driver's transient-local history after a re-subscription)."""
        key = bytes(data)
        if key in self._recent_keys:
            self.duplicates += 1
            return False
        self._recent.append(key)
        self._recent_keys.add(key)
        if len(self._recent) > DEDUP_WINDOW:
            self._recent_keys.discard(self._recent.popleft())
        msg = self._store.deserialize_cdr(data, smabag.SAMPLE_TYPE)
        seq = int(msg.sequence)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.newest_stamp_ns is None or stamp > self.newest_stamp_ns:
            self.newest_stamp_ns = stamp
        if self.last_sequence is not None and seq > self.last_sequence + 1:
            self.sequence_gaps += seq - self.last_sequence - 1
        self.last_sequence = seq
        return True

    def finish(self) -> None:
        """Drain the queue, stop the thread and finalise the bag."""
        self.queue.put(_STOP)
        self.thread.join()
        try:
            self.writer.set_custom_data("sma.dropped", str(sum(self.dropped.values())))
            self.writer.set_custom_data("sma.sample_sequence_gaps", str(self.sequence_gaps))
            self.writer.set_custom_data("sma.sample_duplicates_dropped", str(self.duplicates))
            self.writer.close()
        except Exception as exc:  # e.g. disk full: say so, keep what is on disk
            self.error = self.error or f"closing the bag: {type(exc).__name__}: {exc}"
            self.logger.error(f"bag {self.path} not finalised: {self.error}")

    @property
    def written(self) -> int:
        return self.writer.message_count

    def summary(self) -> str:
        """Counts so far; with the newest sample stamp written (seconds, as ROS logs print
        time), so a reader can tell a recorder still draining a history from one caught up."""
        dt = time.monotonic() - self.started
        parts = [f"{t} {self.writer.counts.get(t, 0)}" for t in self.received if self.received[t]]
        newest = self.newest_stamp_ns
        newest = ("" if newest is None else
                  f"; newest sample stamp {newest // 1_000_000_000}.{newest % 1_000_000_000:09d}")
        return (f"{self.written} messages in {dt:.1f} s ({', '.join(parts) or 'none yet'}); "
                f"dropped {sum(self.dropped.values())}, lost upstream "
                f"{self.sequence_gaps}, re-delivered (dropped) {self.duplicates}, "
                f"queue max {self.max_queue}{newest}")


class RecorderNode(Node):
    """Records the driver's topics; starts, stops and fits on request."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        self._declare_parameters()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._lock = threading.Lock()
        self._recording: _Recording | None = None
        self._last_bag: Path | None = None
        self._subs = {}
        self._sub_reliability = {}
        self._sub_durability = {}
        self._topics = {}

        from sma_msgs.srv import StartRecording, StopRecording

        for entry in self.get_parameter("topics").value:
            name, typ = _parse_topic(entry)
            self._topics[name] = typ
        for name in self._topics:
            self._subscribe(name, self._choose_reliability(name), self._choose_durability(name))

        self.create_service(StartRecording, "~/start", self._srv_start)
        self.create_service(StopRecording, "~/stop", self._srv_stop)
        self.create_timer(1.0, self._adapt_qos)
        self.create_timer(self.get_parameter("stats_period").value, self._log_stats)
        self.get_logger().info(f"subscribed to {', '.join(self._topics)}")
        if self.get_parameter("autostart").value:
            ok, message, _ = self.start(self.get_parameter("bag_path").value)
            if not ok:
                raise RuntimeError(message)

    # --- parameters -----------------------------------------------------------
    def _declare_parameters(self) -> None:
        def desc(text, **kw):
            return ParameterDescriptor(description=text, **kw)
        self.declare_parameter("topics", DEFAULT_TOPICS, desc(
            "topics to record: '/name' for the suite's topics, '/name:pkg/msg/Type' for others",
            read_only=True))
        self.declare_parameter("output_dir", "recordings", desc(
            "directory where a new bag is created when ~/start gets no path"))
        self.declare_parameter("bag_path", "", desc(
            "bag directory for autostart ('' = a new one in output_dir)"))
        self.declare_parameter("autostart", False, desc(
            "start recording when the node starts", read_only=True))
        self.declare_parameter("storage", "mcap", desc(
            "rosbag2 storage of new bags: mcap or sqlite3"))
        self.declare_parameter("chunk_seconds", 1.0, desc(
            "MCAP: close a chunk every this many seconds of messages (s); a SIGKILL loses at most "
            "this much. 0 = rosbags' 1 MiB chunks",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=60.0, step=0.0)]))
        self.declare_parameter("queue_size", 100000, desc(
            "messages the writer queue holds before dropping (and counting) new ones",
            integer_range=[IntegerRange(from_value=100, to_value=10_000_000, step=1)]))
        self.declare_parameter("qos_depth", 10000, desc(
            "history depth of the subscriptions: messages the middleware keeps while the "
            "callback is behind (10000 = 20 s at 500 Hz; a loaded machine stalled it 2.8 s)",
            read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=100_000, step=1)]))
        self.declare_parameter("qos_reliability", "auto", desc(
            "reliability of the subscriptions: reliable, best_effort, or auto (reliable unless a "
            "publisher offers best effort, re-checked every second)", read_only=True))
        self.declare_parameter("qos_durability", "auto", desc(
            "durability of the subscriptions: transient_local (get a driver's last samples "
            "published before this recorder matched it), volatile, or auto (transient_local if "
            "every publisher offers it, volatile if one does not; with no publisher yet, "
            "transient_local on /sma/sample only; re-checked every second)", read_only=True))
        self.declare_parameter("write_csv", False, desc(
            "on stop, also write the record as <bag>.csv (shared/spec/data-format.md)"))
        self.declare_parameter("rig_file", "", desc(
            "rig YAML for ~/fit when the request gives none ('' = suite defaults)"))
        self.declare_parameter("fit_on_stuck", "refuse", desc(
            "~/fit of a record with a sensor stuck at one value: refuse (default), split "
            "(fit the pieces around it) or ignore (fit it as it is), one of " + ", ".join(ON_STUCK)))
        self.declare_parameter("fit_on_jump", "refuse", desc(
            "~/fit of a record whose clock jumps against its sample count: refuse (default) or "
            "split at the jump, one of " + ", ".join(ON_JUMP)))
        self.declare_parameter("stats_period", 5.0, desc(
            "seconds between progress lines in the log while recording", read_only=True,
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=3600.0, step=0.0)]))
        names = ("topics", "output_dir", "storage", "qos_reliability", "qos_durability",
                 "fit_on_stuck", "fit_on_jump")
        reason = self._check({n: self.get_parameter(n).value for n in names})
        if reason:
            raise ValueError(f"bad parameter: {reason}")

    def _check(self, values: dict) -> str | None:
        """Reason a set of parameter values is refused, or None."""
        if "storage" in values and values["storage"] not in STORAGES:
            return f"storage must be one of {STORAGES}, got {values['storage']!r}"
        if "qos_reliability" in values and values["qos_reliability"] not in RELIABILITY:
            return f"qos_reliability must be one of {RELIABILITY}, got {values['qos_reliability']!r}"
        if "qos_durability" in values and values["qos_durability"] not in DURABILITY:
            return f"qos_durability must be one of {DURABILITY}, got {values['qos_durability']!r}"
        if "topics" in values:
            try:
                for entry in values["topics"]:
                    _parse_topic(entry)
            except ValueError as exc:
                return str(exc)
            if not values["topics"]:
                return "topics must name at least one topic"
        if "output_dir" in values and not str(values["output_dir"]).strip():
            return "output_dir must not be empty"
        for name, choices in (("fit_on_stuck", ON_STUCK), ("fit_on_jump", ON_JUMP)):
            if name in values and values[name] not in choices:
                return f"{name} must be one of {', '.join(choices)}, got {values[name]!r}"
        return None

    def _on_set_parameters(self, params) -> SetParametersResult:
        reason = self._check({p.name: p.value for p in params})
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    # --- subscriptions ----------------------------------------------------------
    def _choose_reliability(self, topic: str) -> ReliabilityPolicy:
        mode = self.get_parameter("qos_reliability").value
        if mode == "reliable":
            return ReliabilityPolicy.RELIABLE
        if mode == "best_effort":
            return ReliabilityPolicy.BEST_EFFORT
        offered = [p.qos_profile.reliability for p in self.get_publishers_info_by_topic(topic)]
        if any(r == ReliabilityPolicy.BEST_EFFORT for r in offered):
            return ReliabilityPolicy.BEST_EFFORT
        return ReliabilityPolicy.RELIABLE

    def _choose_durability(self, topic: str) -> DurabilityPolicy:
        mode = self.get_parameter("qos_durability").value
        if mode != "auto":
            return DurabilityPolicy[mode.upper()]
        offered = [p.qos_profile.durability for p in self.get_publishers_info_by_topic(topic)]
        if not offered:
            # The drivers offer /sma/sample transient-local (sma_plant.contract); the rest of
            # the suite's topics are volatile, and a volatile writer never matches a
            # transient-local reader.
            return (DurabilityPolicy.TRANSIENT_LOCAL if topic == smabag.SAMPLE_TOPIC
                    else DurabilityPolicy.VOLATILE)
        if all(d == DurabilityPolicy.TRANSIENT_LOCAL for d in offered):
            return DurabilityPolicy.TRANSIENT_LOCAL
        return DurabilityPolicy.VOLATILE

    def _subscribe(self, topic: str, reliability: ReliabilityPolicy,
                   durability: DurabilityPolicy) -> None:
        from rclpy.event_handler import SubscriptionEventCallbacks
        old = self._subs.pop(topic, None)
        if old is not None:
            self.destroy_subscription(old)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                         depth=self.get_parameter("qos_depth").value,
                         reliability=reliability, durability=durability)
        cls = _message_class(self._topics[topic])

        heard = [False]

        def on_message(data, topic=topic):
            stamp = self.get_clock().now().nanoseconds
            with self._lock:
                if self._recording is not None:
                    self._recording.offer(topic, stamp, data)
            if not heard[0]:
                heard[0] = True
                self.get_logger().info(f"first message on {topic}")

        # No QoS event handlers: each would add a waitable that the executor
        # rebuilds into its wait set on every message (measured: the largest
        # cost at 500 Hz). Losses are counted by the Sample sequence instead.
        self._subs[topic] = self.create_subscription(
            cls, topic, on_message, qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self._sub_reliability[topic] = reliability
        self._sub_durability[topic] = durability

    def _adapt_qos(self) -> None:
        if (self.get_parameter("qos_reliability").value != "auto"
                and self.get_parameter("qos_durability").value != "auto"):
            return
        for topic in self._topics:
            if not self.get_publishers_info_by_topic(topic):
                continue
            want = (self._choose_reliability(topic), self._choose_durability(topic))
            have = (self._sub_reliability.get(topic), self._sub_durability.get(topic))
            if want != have:
                self.get_logger().info(f"{topic}: the publishers offer "
                                       f"{want[0].name.lower()}, {want[1].name.lower()}: "
                                       "subscribing with it")
                self._subscribe(topic, *want)

    def _qos_record(self, topic: str) -> list[dict]:
        """The QoS the topic's publishers offer (what rosbag2 stores for ``ros2 bag
        play``); the subscription's own when no publisher is known yet."""
        offered = [p.qos_profile for p in self.get_publishers_info_by_topic(topic)]
        if offered:
            return [{"history": q.history.name.lower(), "depth": int(q.depth),
                     "reliability": q.reliability.name.lower(),
                     "durability": q.durability.name.lower()} for q in offered]
        return [{"history": "keep_last", "depth": self.get_parameter("qos_depth").value,
                 "reliability": self._sub_reliability[topic].name.lower(),
                 "durability": self._sub_durability[topic].name.lower()}]

    # --- recording ----------------------------------------------------------------
    def _new_bag_path(self) -> Path:
        base = Path(self.get_parameter("output_dir").value)
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%d-%H%M%S")
        path = base / f"sma_{stamp}"
        k = 1
        while path.exists():
            path = base / f"sma_{stamp}_{k}"
            k += 1
        return path

    def start(self, path: str = "") -> tuple[bool, str, str]:
        """Start a recording; (success, message, bag path)."""
        with self._lock:
            if self._recording is not None:
                return False, f"already recording to {self._recording.path}", str(self._recording.path)
        bag = Path(path) if path else self._new_bag_path()
        if bag.exists():
            return False, f"{bag} exists already: a bag is never overwritten", str(bag)
        bag.parent.mkdir(parents=True, exist_ok=True)
        try:
            rec = _Recording(bag, self._topics, {t: self._qos_record(t) for t in self._topics},
                             storage=self.get_parameter("storage").value,
                             chunk_seconds=self.get_parameter("chunk_seconds").value,
                             queue_size=self.get_parameter("queue_size").value,
                             logger=self.get_logger(),
                             custom_data={"sma.recorder": "sma_identification/recorder"})
        except Exception as exc:
            return False, f"cannot create bag {bag}: {type(exc).__name__}: {exc}", str(bag)
        with self._lock:
            self._recording = rec
        self.get_logger().info(f"recording to {bag}")
        return True, f"recording to {bag}", str(bag)

    def stop(self) -> dict:
        """Stop and finalise the recording; counts and paths."""
        with self._lock:
            rec, self._recording = self._recording, None
        if rec is None:
            return {"success": False, "message": "not recording"}
        rec.finish()
        self._last_bag = rec.path
        out = {"success": rec.error is None, "path": str(rec.path), "csv_path": "",
               "messages": rec.written, "dropped": sum(rec.dropped.values()),
               "lost_upstream": rec.sequence_gaps}
        message = f"finalised {rec.path}: {rec.summary()}"
        if rec.error:
            message += f"; writer error: {rec.error}"
        if self.get_parameter("write_csv").value and rec.error is None:
            try:
                from sma_core.record import write_csv
                record = smabag.read_bag(rec.path, on_gap="split")
                csv_path = rec.path.with_name(rec.path.name + ".csv")
                write_csv(record, csv_path)
                out["csv_path"] = str(csv_path)
                message += f"; CSV {csv_path}"
            except Exception as exc:
                message += f"; CSV not written: {exc}"
        out["message"] = message
        (getattr(self, "_final_logger", None) or self.get_logger()).info(message)
        return out

    def _log_stats(self) -> None:
        with self._lock:
            rec = self._recording
        if rec is not None:
            self.get_logger().info(f"recording {rec.path}: {rec.summary()}")

    @property
    def lock(self) -> threading.Lock:
        return self._lock

    @property
    def recording(self):
        """The recording in progress, or None."""
        return self._recording

    @property
    def last_bag(self) -> Path | None:
        """The last finished recording."""
        return self._last_bag

    def finish(self) -> None:
        """Finalise any recording (shutdown path: logs without /rosout)."""
        if self._recording is not None:
            self._final_logger = rclpy.logging.get_logger(f"{self.get_name()}_shutdown")
            self.stop()

    # --- services -----------------------------------------------------------------
    def _srv_start(self, request, response):
        response.success, response.message, response.path = self.start(request.path)
        return response

    def _srv_stop(self, request, response):
        out = self.stop()
        for k, v in out.items():
            setattr(response, k, v)
        return response

class FitServer(Node):
    """The ``fit`` service of the recorder, in a node and thread of its own so
    that a fit lasting minutes never holds up the recorder's subscriptions."""

    def __init__(self, recorder: "RecorderNode", **kwargs):
        super().__init__(f"{recorder.get_name()}_fit", namespace=recorder.get_namespace(), **kwargs)
        from sma_msgs.msg import FitSummary
        from sma_msgs.srv import FitRecording
        self._recorder = recorder
        self._FitSummary = FitSummary
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._summary_pub = self.create_publisher(FitSummary, "/sma/identification/summary", latched)
        self.create_service(FitRecording, f"{recorder.get_fully_qualified_name()}/fit", self._srv_fit)

    def _srv_fit(self, request, response):
        path = request.path or (str(self._recorder.last_bag) if self._recorder.last_bag else "")
        if not path:
            response.success, response.message = False, "nothing recorded yet and no path given"
            return response
        with self._recorder.lock:
            if self._recorder.recording is not None and Path(path) == self._recorder.recording.path:
                response.success = False
                response.message = f"{path} is still being recorded: call ~/stop first"
                return response
        mode = request.mode or "diagnose"
        if mode not in ("diagnose", "fit"):
            response.success = False
            response.message = f"mode must be 'diagnose' or 'fit', got {mode!r}"
            return response
        try:
            from sma_core.identify import api
            run = {"diagnose": api.diagnose, "fit": api.fit}[mode]
        except (ImportError, AttributeError) as exc:
            response.success = False
            response.message = ("not available: the identification (sma_core.identify.api.diagnose) "
                                f"is not installed ({exc})")
            return response
        out_dir = Path(request.out_dir or f"{path.rstrip('/')}_fit")
        rig = request.rig or self._recorder.get_parameter("rig_file").value or None
        try:
            from sma_core.record import load_record
            record = load_record([path], on_gap="split", rig=rig)
            log = self.get_logger()
            # The record checks (stuck sensor, clock jump) as sma-identify runs them.
            kwargs = {"effects": list(request.effects),
                      "on_stuck": self._recorder.get_parameter("fit_on_stuck").value,
                      "on_jump": self._recorder.get_parameter("fit_on_jump").value}
            if mode == "fit":
                kwargs["diagnosis"] = False
            log.info(f"{mode} of {path} into {out_dir}")
            result = run(record, out_dir, rig=record.rig, progress=log.info, **kwargs)
            report = _report_of(result, out_dir)
        except RecordError as exc:
            # A refused record: its reason, with the repairs named as this node's parameters.
            msg = name_repairs(str(exc), lambda key, value: f"fit_{key}:={value}")
            self.get_logger().error(f"fit of {path} refused: {msg}")
            response.success, response.message = False, f"record refused: {msg}"
            return response
        except Exception as exc:
            self.get_logger().error(f"fit of {path} failed:\n{traceback.format_exc()}")
            response.success, response.message = False, f"fit failed: {type(exc).__name__}: {exc}"
            return response
        self._summary_pub.publish(_summary_message(self._FitSummary, report, path, out_dir,
                                                   self.get_clock().now().to_msg()))
        response.success, response.report_path = True, str(out_dir)
        response.message = f"report in {out_dir}"
        return response



def _report_of(result, out_dir: Path) -> dict:
    """The report dict of ``diagnose``'s result (a dict, a path or None -> out_dir/report.json)."""
    import json
    if isinstance(result, dict):
        return result
    if hasattr(result, "to_dict"):
        return result.to_dict()
    path = Path(result) if isinstance(result, (str, Path)) else out_dir
    if path.is_dir():
        path = path / "report.json"
    return json.loads(path.read_text())


def _summary_message(FitSummary, report: dict, record: str, out_dir: Path, stamp):
    """FitSummary from a report of shared/spec/data-format.md."""
    msg = FitSummary()
    msg.header.stamp = stamp
    msg.record = str(record)
    base = report.get("baseline", {})
    msg.effects = [str(e) for e in base.get("effects", [])]
    params = base.get("parameters", {})
    msg.parameter_names = list(map(str, params))
    msg.parameter_values = [float(v) for v in params.values()]
    fits = base.get("fit_percent", {})
    msg.channels = list(map(str, fits))
    msg.fit_percent = [float("nan") if v is None else float(v) for v in fits.values()]
    msg.bic = float(base.get("bic", float("nan")))
    verdict = report.get("verdict", {})
    msg.missing_effect = verdict.get("missing_effect") or ""
    msg.confidence = str(verdict.get("confidence", ""))
    msg.report_path = str(out_dir)
    return msg


def main(args=None) -> None:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    node = fit_node = fit_executor = fit_thread = None
    try:
        node = RecorderNode()
        fit_node = FitServer(node)
        fit_executor = SingleThreadedExecutor()
        fit_executor.add_node(fit_node)
        fit_thread = threading.Thread(target=_spin_quietly, args=(fit_executor,),
                                      name="fit-service")
        fit_thread.start()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            node.finish()
        rclpy.try_shutdown()
        if fit_thread is not None:
            fit_executor.shutdown(timeout_sec=5.0)
            fit_thread.join()
        for n in (fit_node, node):
            if n is not None:
                n.destroy_node()


def _spin_quietly(executor) -> None:
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # The context was shut down under this executor (SIGINT): the process is ending.


if __name__ == "__main__":
    main()
