"""The one seam to rclpy's private API, each path with its public fallback.

Two things the suite needs are not in rclpy's public API:

- taking a subscription's messages from the caller's own loop, without an
  executor (an executor wake-up costs ~0.7 ms of CPU here, a third of a 2 ms
  DAQ period): ``Subscription.handle.take_message(msg_type, raw)``, what
  rclpy's executors call;
- publishing serialized bytes with the GIL released, so a reader that stops
  while it holds a Fast DDS shared-memory lock delays delivery, never the
  driver's loop (docs/faults.md): ``rcl_publish_serialized_message`` through
  ctypes on ``Publisher.handle.pointer``.

Both were verified on the rclpy of :data:`VERIFIED_RCLPY` (the wheel
``ros-rclpy==7.1.6`` of requirements/ros-jazzy.txt carries rclpy 7.1.5) and
are used only there, only when the attributes they need exist, and unless
``SMA_ROS_PUBLIC_API=1``. Otherwise :data:`PRIVATE` is False and the callers
fall back to the public API: a subscription whose callback queues the messages
(run by the node's executor), and ``Publisher.publish`` of the bytes (the GIL
held during the call). ``test/test_sma_ros_private.py`` pins this to the version.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import os

#: rclpy versions whose private paths were verified (the ``rclpy`` distribution's version).
VERIFIED_RCLPY = ('7.1.5',)


def rclpy_version() -> str:
    """The version of the installed ``rclpy`` distribution ('' when unknown)."""
    try:
        return importlib.metadata.version('rclpy')
    except importlib.metadata.PackageNotFoundError:
        return ''


class _Allocator(ctypes.Structure):
    """rcutils_allocator_t (unused by a publish, but part of the struct)."""

    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _SerializedMessage(ctypes.Structure):
    """rcl_serialized_message_t (rcutils_uint8_array_t)."""

    _fields_ = [('buffer', ctypes.c_void_p), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


class _ErrorString(ctypes.Structure):
    """rcutils_error_string_t."""

    _fields_ = [('str', ctypes.c_char * 1024)]


def _load_rcl():
    """librcl and librcutils as rclpy loaded them (dlopen finds a loaded soname); None if absent."""
    try:
        rcl = ctypes.CDLL('librcl.so')
        rcutils = ctypes.CDLL('librcutils.so')
        publish = rcl.rcl_publish_serialized_message
    except (OSError, AttributeError):
        return None
    publish.argtypes = [ctypes.c_void_p, ctypes.POINTER(_SerializedMessage), ctypes.c_void_p]
    publish.restype = ctypes.c_int32
    rcutils.rcutils_get_error_string.restype = _ErrorString
    rcutils.rcutils_reset_error.restype = None
    return rcl, rcutils


def _private_available() -> tuple[bool, str]:
    """(use the private paths, why not when not)."""
    if os.environ.get('SMA_ROS_PUBLIC_API') == '1':
        return False, 'SMA_ROS_PUBLIC_API=1'
    version = rclpy_version()
    if version not in VERIFIED_RCLPY:
        return False, f'rclpy {version or "(unknown)"} is not one of {", ".join(VERIFIED_RCLPY)}'
    import rclpy  # noqa: F401  (loads librcl before the dlopen below)
    from rclpy.publisher import Publisher
    from rclpy.subscription import Subscription
    for cls, attr in ((Subscription, 'handle'), (Publisher, 'handle')):
        if not hasattr(cls, attr):
            return False, f'rclpy {version}: {cls.__name__}.{attr} is missing'
    if _load_rcl() is None:
        return False, 'librcl.so has no rcl_publish_serialized_message'
    return True, ''


PRIVATE, WHY_PUBLIC = _private_available()
_LIBS = _load_rcl() if PRIVATE else None


def take_messages(subscription, limit: int = 100000, with_info: bool = False) -> list:
    """The messages waiting on ``subscription`` (at most ``limit``), oldest first; with
    ``with_info``, ``(msg, info)`` pairs (info: the MessageInfo dict rclpy's executors pass).

    Private path only (:data:`PRIVATE`): the subscription must be one no executor
    takes from (``sma_ros.polled.PolledSubscription`` sees to that)."""
    out = []
    with subscription.handle:
        while len(out) < limit:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if taken is None:
                break
            out.append(taken if with_info else taken[0])
    return out


def publish_serialized(publisher, data: bytes) -> str | None:
    """Publish serialized ``data`` on ``publisher``; None on success, else the error.

    With :data:`PRIVATE`: ``rcl_publish_serialized_message`` through ctypes, which
    releases the GIL for the call. Else ``Publisher.publish(data)`` (rclpy's public
    API takes serialized bytes; the GIL is held while DDS delivers)."""
    if not PRIVATE:
        try:
            publisher.publish(data)
        except Exception as exc:  # noqa: BLE001 (a publisher destroyed meanwhile)
            return f'{type(exc).__name__}: {exc}'
        return None
    rcl, rcutils = _LIBS
    msg = _SerializedMessage(ctypes.cast(ctypes.c_char_p(data), ctypes.c_void_p),
                             len(data), len(data), _Allocator())
    try:
        # The handle's context keeps the rcl publisher alive through the call.
        with publisher.handle:
            ret = rcl.rcl_publish_serialized_message(publisher.handle.pointer,
                                                     ctypes.byref(msg), None)
    except Exception as exc:  # noqa: BLE001 (a publisher destroyed meanwhile)
        return f'{type(exc).__name__}: {exc}'
    if ret != 0:
        why = rcutils.rcutils_get_error_string().str.decode(errors='replace')
        rcutils.rcutils_reset_error()
        return f'rcl_publish_serialized_message returned {ret}: {why}'
    return None
