"""Serialised CDR messages in and out with one copy fewer than rclpy's raw paths.

rclpy's ``Publisher.publish_raw`` takes a ``std::string``: pybind11 copies the Python buffer
into it, then the RMW copies it again into its own sample (and Fast DDS's shared-memory
transport once more into the segment). For a 28 MB cloud that first copy is a quarter of the
publish (about 4 ms of 17 here, docs/globalizer.md). :func:`publish_serialized` hands rcl
the buffer itself instead: ``rcl_publish_serialized_message`` through ctypes on the very
``librcl`` that rclpy loaded, with the publisher's own ``rcl_publisher_t`` (rclpy exposes its
address as ``Publisher.handle.pointer``). ctypes releases the GIL for the call, as rclpy does.

Taking is the mirror image: rclpy's raw take copies the RMW's serialised message into a
Python ``bytes``. :func:`take_serialized` lets rcl write into a buffer that Python then
views in place (a ``memoryview``; the buffer is freed with its last view), and
:func:`serialized_take_executor` uses it for the subscriptions marked by
:func:`take_in_place`. Their callbacks get a ``memoryview`` instead of ``bytes`` (both are
bytes-like; under another executor they get ``bytes``).

If that is not possible (another platform, a library not found, an rcl error) both fall
back to rclpy's path, so the result is the same message either way; :func:`fast_path` says
which one is in use.  The ctypes path relies on what no API promises (the layout of two
rcutils structs, copied below; rclpy's private ``rclpy.impl`` and ``handle.pointer``), so
it is used only on the rclpy, rcl and rcutils versions it was tested with
(:data:`TESTED_VERSIONS`); on any other the nodes take rclpy's path, saying so in one log
line.  ``LSMETRO_FAST_PUBLISH=0`` turns the fast path off, ``=force`` uses it on untested
versions too.
"""
from __future__ import annotations

import ctypes
import os

import numpy as np

_STATE: dict = {'tried': False, 'lib': None, 'alloc': None, 'error': ''}

#: the versions the ctypes path was tested with: the ROS 2 Kilted wheels (ros-rclpy 9.1.2)
TESTED_VERSIONS = {'rclpy': ('9.1.2',), 'rcl': ('10.1.3',), 'rcutils': ('6.9.8',)}


def installed_versions() -> dict[str, str | None]:
    """The versions of rclpy, rcl and rcutils in use (None where none is found): from the
    wheels' metadata (``ros-<name>``, ``<name>``), else the ``package.xml`` of a sourced
    ROS install (``AMENT_PREFIX_PATH``)."""
    import importlib.metadata
    import re

    out: dict[str, str | None] = {}
    for name in TESTED_VERSIONS:
        out[name] = None
        for dist in (f'ros-{name}', name):
            try:
                out[name] = importlib.metadata.version(dist)
                break
            except importlib.metadata.PackageNotFoundError:
                continue
        for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
            if out[name] is not None or not prefix:
                break
            try:
                with open(os.path.join(prefix, 'share', name, 'package.xml')) as f:
                    m = re.search(r'<version>\s*([^<\s]+)\s*</version>', f.read())
            except OSError:
                continue
            out[name] = m[1] if m else None
    return out


def _untested() -> str:
    """Why the installed versions are not the tested ones ('' when they are)."""
    got = installed_versions()
    bad = [f'{k} {got[k] or "(version unknown)"}' for k, ok in TESTED_VERSIONS.items()
           if got[k] not in ok]
    if not bad:
        return ''
    return ('untested ' + ', '.join(bad) + ' (tested with ' +
            ', '.join(f'{k} {"/".join(v)}' for k, v in TESTED_VERSIONS.items()) + ')')


class _Allocator(ctypes.Structure):
    # rcutils_allocator_t
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _SerializedMessage(ctypes.Structure):
    # rcl_serialized_message_t = rcutils_uint8_array_t
    _fields_ = [('buffer', ctypes.c_void_p), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


def _loaded_library(stem: str) -> str:
    """Path of the already-loaded ``<stem>.so`` of this process (Linux), else the bare name
    (the dynamic loader then matches the loaded library by its soname)."""
    try:
        with open('/proc/self/maps') as f:
            for line in f:
                path = line.rsplit(None, 1)[-1]
                if os.path.basename(path) == f'{stem}.so':
                    return path
    except OSError:
        pass
    return f'{stem}.so'


def _load() -> None:
    _STATE['tried'] = True
    choice = os.environ.get('LSMETRO_FAST_PUBLISH', '1')
    if choice == '0':
        _STATE['error'] = 'LSMETRO_FAST_PUBLISH=0'
        return
    why = '' if choice == 'force' else _untested()
    if why:
        _STATE['error'] = why
        import rclpy.logging

        rclpy.logging.get_logger('lsmetro_ros').warning(
            f"serialised fast path off: {why}; using rclpy's own publish and take "
            '(LSMETRO_FAST_PUBLISH=force uses it anyway)')
        return
    try:
        import rclpy.impl.implementation_singleton  # loads librcl first

        rcl = ctypes.CDLL(_loaded_library('librcl'))
        rcutils = ctypes.CDLL(_loaded_library('librcutils'))
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        rcutils.rcutils_get_default_allocator.argtypes = []
        fn = rcl.rcl_publish_serialized_message
        fn.argtypes = [ctypes.c_void_p, ctypes.POINTER(_SerializedMessage), ctypes.c_void_p]
        fn.restype = ctypes.c_int
        take = rcl.rcl_take_serialized_message
        take.argtypes = [ctypes.c_void_p, ctypes.POINTER(_SerializedMessage), ctypes.c_void_p,
                         ctypes.c_void_p]
        take.restype = ctypes.c_int
        fini = rcutils.rcutils_uint8_array_fini
        fini.argtypes = [ctypes.POINTER(_SerializedMessage)]
        fini.restype = ctypes.c_int
        _STATE['alloc'] = rcutils.rcutils_get_default_allocator()
        _STATE.update(take=take, fini=fini)
        _STATE['lib'] = fn
    except (OSError, AttributeError, ImportError) as e:
        _STATE['error'] = f'{type(e).__name__}: {e}'


def fast_path() -> bool:
    """True when :func:`publish_serialized` hands rcl the buffer directly."""
    if not _STATE['tried']:
        _load()
    return _STATE['lib'] is not None


def publish_serialized(pub, data) -> None:
    """Publish the serialised CDR message ``data`` (bytes, bytearray, memoryview or a uint8
    numpy array; C-contiguous) on the rclpy publisher ``pub``."""
    if fast_path():
        buf = np.frombuffer(data, dtype=np.uint8)
        msg = _SerializedMessage(buf.ctypes.data, buf.size, buf.size, _STATE['alloc'])
        with pub.handle:
            rc = _STATE['lib'](pub.handle.pointer, ctypes.byref(msg), None)
        if rc == 0:
            return
        # RCL_RET_PUBLISHER_INVALID or an RMW error: let rclpy raise its own exception
    if isinstance(data, bytes):
        pub.publish(data)
        return
    try:
        with pub.handle:
            pub.handle.publish_raw(data)
    except TypeError:
        pub.publish(bytes(data))


# rcl_ret_t of a take that found nothing (rcl/types.h)
_RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401


class _Owned:
    """Frees an rcl-allocated serialised message when the last view of it goes."""

    __slots__ = ('fini', 'msg')

    def __init__(self, msg, fini):
        self.msg, self.fini = msg, fini

    def __del__(self):
        if self.msg.buffer:
            self.fini(ctypes.byref(self.msg))


def take_serialized(subscription_pointer: int):
    """Take one serialised message from the ``rcl_subscription_t`` at ``subscription_pointer``
    into an rcl-allocated buffer: a read-write ``memoryview`` of it, or None if nothing was
    waiting. Raises RuntimeError on an rcl error."""
    msg = _SerializedMessage(None, 0, 0, _STATE['alloc'])
    rc = _STATE['take'](subscription_pointer, ctypes.byref(msg), None, None)
    owner = _Owned(msg, _STATE['fini'])
    if rc == _RCL_RET_SUBSCRIPTION_TAKE_FAILED:
        return None
    if rc != 0:
        raise RuntimeError(f'rcl_take_serialized_message failed ({rc})')
    arr = (ctypes.c_uint8 * msg.buffer_length).from_address(msg.buffer)
    arr._owner = owner              # the buffer lives as long as a view of it
    return memoryview(arr).cast('B')


def take_in_place(subscription):
    """Mark a ``raw=True`` rclpy subscription for the in-place take of
    :func:`serialized_take_executor`; returns it."""
    subscription._lsmetro_take_in_place = True
    return subscription


def serialized_take_executor(**kwargs):
    """An executor for nodes with :func:`take_in_place` subscriptions: rclpy's
    ``SingleThreadedExecutor`` whose take of such a subscription goes through
    :func:`take_serialized` (rclpy's own take for the others, and for all where the fast
    path is not available)."""
    from rclpy.executors import SingleThreadedExecutor

    cls = _executor_class() if fast_path() else SingleThreadedExecutor
    return cls(**kwargs)


def _executor_class():
    """The executor class (built on first use: rclpy is imported only then)."""
    if 'executor_cls' in _STATE:
        return _STATE['executor_cls']
    from rclpy.exceptions import InvalidHandle
    from rclpy.executors import SingleThreadedExecutor, await_or_execute

    class _SerializedTakeExecutor(SingleThreadedExecutor):
        def _take_subscription(self, sub):
            if not getattr(sub, '_lsmetro_take_in_place', False):
                return super()._take_subscription(sub)
            try:
                with sub.handle:
                    data = take_serialized(sub.handle.pointer)
            except InvalidHandle:
                return None
            if data is None:
                return None

            async def _execute() -> None:
                await await_or_execute(sub.callback, data)

            return _execute

    _STATE['executor_cls'] = _SerializedTakeExecutor
    return _SerializedTakeExecutor
