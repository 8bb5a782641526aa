"""Writes that keep the GIL: how a real-time sampling thread puts a cut on the link.

Python's socket and ``os`` writes let go of the GIL for the system call and take it
back afterwards. A SCHED_FIFO thread that does so waits, after its bytes have left,
for whichever thread took the GIL meanwhile; on a loaded machine that thread may be
descheduled for milliseconds (``test/bench/gil_switch.py``, 4 busy processes on 2
cores, switch interval 0.25 ms: max 5.7-13.8 ms per write). Between two frames of a
cut, or before its timestamp, that wait is the cut's delay.

These call libc's ``send(2)``/``write(2)`` through :class:`ctypes.PyDLL`, which keeps
the GIL: the call never blocks (``MSG_DONTWAIT``, or a descriptor in non-blocking
mode), takes microseconds, and the thread goes on at once. A full buffer returns
the count accepted; the caller sends the rest the ordinary (GIL-releasing) way.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
import socket

_libc = ctypes.PyDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
_send = _libc.send
_send.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t, ctypes.c_int)
_send.restype = ctypes.c_ssize_t
_write = _libc.write
_write.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t)
_write.restype = ctypes.c_ssize_t

_AGAIN = (errno.EAGAIN, errno.EWOULDBLOCK, errno.EINTR)


def _result(n: int) -> int:
    if n >= 0:
        return n
    err = ctypes.get_errno()
    if err in _AGAIN:
        return 0
    raise OSError(err, os.strerror(err))


def send_now(fd: int, data: bytes) -> int:
    """``send(fd, data, MSG_DONTWAIT | MSG_NOSIGNAL)`` with the GIL held.

    Returns the number of bytes the kernel accepted (0 when the socket's send
    buffer is full); raises :class:`OSError` for any other failure (a reset or
    closed connection: no SIGPIPE).
    """
    flags = socket.MSG_DONTWAIT | getattr(socket, "MSG_NOSIGNAL", 0)
    return _result(_send(fd, data, len(data), flags))


def write_now(fd: int, data: bytes) -> int:
    """``write(fd, data)`` with the GIL held, for a descriptor in non-blocking mode.

    Returns the bytes accepted (0 when the device's buffer is full). Raises
    :class:`ValueError` for a blocking descriptor (the call could then stall every
    thread of the process) and :class:`OSError` for a failed write.
    """
    if os.get_blocking(fd):
        raise ValueError(f"file descriptor {fd} is in blocking mode: write_now would hold the "
                         "GIL while it blocks")
    return _result(_write(fd, data, len(data)))


__all__ = ["send_now", "write_now"]
