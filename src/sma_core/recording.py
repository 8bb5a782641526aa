"""A bag being recorded from raw messages: a queue, a writer thread, counts. ROS-free.

The recorder node (``sma_identification/recorder``) hands every message it
receives, as the serialized bytes that came off the wire, to :meth:`Recording.offer`
(never blocks: with a full queue the message is counted as dropped); one thread
writes them with :class:`sma_core.bag.BagWriter` and puts a pending MCAP chunk on
disk when nothing arrives for a chunk's time. On the Sample topic it counts the
sequence gaps (samples lost upstream) and writes a sample delivered twice once
(byte for byte: a driver's transient-local history delivered again after a
re-subscription).
"""

from __future__ import annotations

import collections
import queue
import threading
import time
from pathlib import Path

from . import bag as smabag
from .contract import SAMPLE_HISTORY

#: Recent Sample messages (their bytes) kept to drop one delivered again: more than a
#: driver's transient-local history (sma_core.contract.SAMPLE_HISTORY).
DEDUP_WINDOW = 4 * SAMPLE_HISTORY
_STOP = object()


class Recording:
    """One bag being written: the writer thread, its queue and its counts.

    Parameters
    ----------
    path : the bag directory to create.
    topics : {topic: message type} (fully qualified topic names, as stored in the bag).
    qos : {topic: the publishers' offered QoS (a mapping or a list of them)}.
    storage, chunk_seconds, custom_data : as :class:`sma_core.bag.BagWriter`.
    queue_size : messages the queue holds; with a full queue an offer is dropped and counted.
    logger : has ``error(message)`` (a node's logger, a ``logging.Logger``).
    sample_topic : the topic of sma_msgs/Sample, whose sequence is checked and whose
        messages delivered twice are written once (default: the root namespace's).
    """

    def __init__(self, path: Path, topics: dict[str, str], qos: dict[str, dict], *, storage: str,
                 chunk_seconds: float, queue_size: int, logger, custom_data: dict[str, str],
                 sample_topic: str = smabag.SAMPLE_TOPIC):
        self.path = Path(path)
        self.logger = logger
        self.sample_topic = sample_topic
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
                if topic == self.sample_topic and not self._check_sample(data):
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


__all__ = ["DEDUP_WINDOW", "Recording"]
