"""The GIL-holding writes of a cut (sma_core.daq.immediate): what they send, that they never
block, and how they fail. Real sockets and pipes."""
import errno
import os
import socket

import pytest

from sma_core.daq.immediate import send_now, write_now


def test_send_now_delivers_the_bytes():
    a, b = socket.socketpair()
    with a, b:
        assert send_now(a.fileno(), b"\x00\x01cut") == 5
        assert b.recv(16) == b"\x00\x01cut"


def test_send_now_on_a_full_buffer_returns_what_was_taken_without_blocking():
    a, b = socket.socketpair()
    with a, b:
        a.setblocking(True)  # MSG_DONTWAIT must not depend on the socket's own mode
        chunk = b"x" * 4096
        total, n = 0, len(chunk)
        for _ in range(100000):
            n = send_now(a.fileno(), chunk)
            total += n
            if n < len(chunk):
                break
        assert n < len(chunk), "a socket buffer never filled"
        assert send_now(a.fileno(), chunk) == 0
        got = 0
        b.setblocking(False)
        while True:
            try:
                data = b.recv(1 << 20)
            except BlockingIOError:
                break
            got += len(data)
        assert got == total


def test_send_now_to_a_closed_peer_raises_and_raises_no_sigpipe():
    a, b = socket.socketpair()
    b.close()
    with a:
        with pytest.raises(OSError) as info:
            send_now(a.fileno(), b"cut")
        assert info.value.errno in (errno.EPIPE, errno.ECONNRESET)


def test_send_now_on_a_closed_descriptor_raises():
    a, b = socket.socketpair()
    fd = a.fileno()
    a.close()
    b.close()
    with pytest.raises(OSError):
        send_now(fd, b"cut")


def test_write_now_refuses_a_blocking_descriptor_and_names_it():
    r, w = os.pipe()
    try:
        with pytest.raises(ValueError, match=f"file descriptor {w} is in blocking mode"):
            write_now(w, b"SAFE\n")
        assert os.get_blocking(w)
    finally:
        os.close(r)
        os.close(w)


def test_write_now_writes_a_non_blocking_descriptor_and_stops_when_full():
    r, w = os.pipe()
    try:
        os.set_blocking(w, False)
        assert write_now(w, b"SAFE\n") == 5
        assert os.read(r, 16) == b"SAFE\n"
        big = b"y" * (1 << 16)
        total = 0
        while (n := write_now(w, big)) > 0:
            total += n
        assert write_now(w, b"SAFE\n") == 0
        assert total > 0
    finally:
        os.close(r)
        os.close(w)
