"""Publishing off the sampling loop: a queue, and a thread that sends without the GIL.

rclpy's ``Publisher.publish`` calls ``rcl_publish`` with the GIL held. Fast DDS's
shared-memory transport locks each reader's port (an interprocess mutex) inside
that call, and a reader process stopped while one of its threads held the lock
(SIGSTOP, a debugger, a frozen container) blocks the write until it runs again.
With the GIL held, the whole driver process stopped with it: py-spy caught the
plant's 500 Hz loop in ``SharedMemManager::Port::try_push`` for the 0.3 s a
controller was stopped, so its command watchdog never cut (docs/faults.md).

Here the loop only serialises each message (``rclpy.serialization``, CPU work;
the message object may be reused at once) and queues it; one thread publishes
the bytes through :func:`sma_ros.rclpy_private.publish_serialized`, which
releases the GIL for the call (where rclpy's private path is verified; else the
public ``publish`` of the bytes). A stalled reader then holds up delivery, never
the loop.
"""

from __future__ import annotations

import collections
import threading
import time

from rclpy.serialization import serialize_message

from .rclpy_private import publish_serialized

#: A single publish longer than this, s, is reported on /diagnostics (WARN).
STALL_WARN = 0.1

def _topic(publisher) -> str:
    try:
        return publisher.topic_name
    except Exception:  # noqa: BLE001 (destroyed)
        return '(destroyed publisher)'


class Outbox:
    """Queue of messages to publish, sent in order by one thread.

    Parameters
    ----------
    capacity : int
        Messages held at most; with a full queue ``publish`` drops the oldest
        and counts it (the loop never waits).
    logger : rclpy logger, optional: publish errors, one line per second at most.
    threaded : bool
        False: ``publish`` calls the publisher's own ``publish`` at once (a
        simulation faster than real time, where the loop's clock waits with the
        publish anyway and the hand-off would halve the speed: 13x to 7x real
        time measured on the plant).
    """

    def __init__(self, capacity: int = 10000, logger=None, threaded: bool = True):
        if capacity < 1:
            raise ValueError(f'capacity must be at least 1 message, got {capacity!r}')
        self.capacity = int(capacity)
        self._logger = logger
        self._queue: collections.deque = collections.deque()
        self._cv = threading.Condition()
        self._closing = False
        self._busy_since: float | None = None
        self._stall_max = 0.0
        self._error_log_t = -1e9
        self.published = 0
        self.dropped = 0
        self._dropped_reported = 0
        self.errors = 0
        self.threaded = bool(threaded)
        self._thread = threading.Thread(target=self._run, name='outbox', daemon=True)
        if self.threaded:
            self._thread.start()

    def publish(self, publisher, msg) -> None:
        """Serialise ``msg`` now and queue it for ``publisher`` (a lifecycle
        publisher only while activated, as its own ``publish``)."""
        if not getattr(publisher, 'is_activated', True):
            return
        if not self.threaded:
            publisher.publish(msg)
            self.published += 1
            return
        data = serialize_message(msg)
        with self._cv:
            if self._closing:
                return
            if len(self._queue) >= self.capacity:
                self._queue.popleft()
                self.dropped += 1
            self._queue.append((publisher, data))
            if len(self._queue) == 1:  # the thread waits only on an empty queue
                self._cv.notify_all()

    def stats(self) -> dict:
        """Queued now, published/dropped/errors so far, and the longest single
        publish (s) since the last call, a publish still blocked included."""
        with self._cv:
            now = time.monotonic()
            ongoing = 0.0 if self._busy_since is None else now - self._busy_since
            stall, self._stall_max = max(self._stall_max, ongoing), 0.0
            return {'queued': len(self._queue), 'published': self.published,
                    'dropped': self.dropped, 'errors': self.errors, 'stall_max': stall}

    def diagnostics(self) -> tuple[list[tuple[str, str]], str | None]:
        """/diagnostics key-values of the outbox, and a warning (None: none) when
        a publish took longer than STALL_WARN or messages were dropped since the
        last call."""
        out = self.stats()
        values = [('publish_queue', str(out['queued'])),
                  ('publish_stall_max_ms', f'{1e3 * out["stall_max"]:.3f}'),
                  ('publish_dropped', str(out['dropped'])),
                  ('publish_errors', str(out['errors']))]
        warning = None
        if out['dropped'] > self._dropped_reported or out['stall_max'] > STALL_WARN:
            warning = (f'a reader held up delivery: one publish took '
                       f'{1e3 * out["stall_max"]:.0f} ms, {out["dropped"]} messages dropped '
                       f'so far (the loop ran on)')
        self._dropped_reported = out['dropped']
        return values, warning

    def flush(self, timeout: float) -> bool:
        """Wait (at most ``timeout`` s) until everything queued was handed to DDS."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while self._queue or self._busy_since is not None:
                left = deadline - time.monotonic()
                if left <= 0 or not self._thread.is_alive():
                    return False
                self._cv.wait(min(left, 0.05))
        return True

    def close(self, timeout: float = 2.0) -> bool:
        """Send what is queued (at most ``timeout`` s), then stop the thread.
        True if nothing was left unsent."""
        sent = self.flush(timeout)
        with self._cv:
            self._closing = True
            left = len(self._queue)
            self._queue.clear()
            self._cv.notify_all()
        if self.threaded:
            self._thread.join(timeout=0.5)
        return sent and not left

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._queue and not self._closing:
                    self._cv.wait()
                if self._closing:
                    return
                publisher, data = self._queue.popleft()
                self._busy_since = time.monotonic()
                self._cv.notify_all()
            try:
                self._send(publisher, data)
            finally:
                with self._cv:
                    self._stall_max = max(self._stall_max, time.monotonic() - self._busy_since)
                    self._busy_since = None
                    self._cv.notify_all()

    def _send(self, publisher, data: bytes) -> None:
        error = publish_serialized(publisher, data)
        if error is not None:
            self._error(f'{_topic(publisher)}: {error}')
            return
        self.published += 1

    def _error(self, message: str) -> None:
        self.errors += 1
        now = time.monotonic()
        if self._logger is not None and now - self._error_log_t >= 1.0:
            self._error_log_t = now
            self._logger.error(f'publish failed ({self.errors} so far): {message}')


__all__ = ['Outbox', 'STALL_WARN']
