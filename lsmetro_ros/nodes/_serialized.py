"""Publishing serialised CDR bytes with one copy fewer than rclpy's ``publish_raw``.

rclpy's ``Publisher.publish_raw`` takes a ``std::string``: pybind11 copies the Python buffer
into it, then the RMW copies it again into its own sample (and Fast DDS's shared-memory
transport once more into the segment). For a 28 MB cloud that first copy is a quarter of the
publish (about 4 ms of 17 here, docs/globalizer.md). :func:`publish_serialized` hands rcl
the buffer itself instead: ``rcl_publish_serialized_message`` through ctypes on the very
``librcl`` that rclpy loaded, with the publisher's own ``rcl_publisher_t`` (rclpy exposes its
address as ``Publisher.handle.pointer``). ctypes releases the GIL for the call, as rclpy does.

If that is not possible (another platform, a library not found, an rcl error) it falls back
to rclpy's path, so the result is the same message either way; :func:`fast_path` says which
one is in use.
"""
from __future__ import annotations

import ctypes
import os

import numpy as np

_STATE: dict = {'tried': False, 'lib': None, 'alloc': None, 'error': ''}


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
    if os.environ.get('LSMETRO_FAST_PUBLISH', '1') == '0':
        _STATE['error'] = 'LSMETRO_FAST_PUBLISH=0'
        return
    try:
        import rclpy.impl.implementation_singleton  # noqa: F401 - loads librcl first

        rcl = ctypes.CDLL(_loaded_library('librcl'))
        rcutils = ctypes.CDLL(_loaded_library('librcutils'))
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        rcutils.rcutils_get_default_allocator.argtypes = []
        fn = rcl.rcl_publish_serialized_message
        fn.argtypes = [ctypes.c_void_p, ctypes.POINTER(_SerializedMessage), ctypes.c_void_p]
        fn.restype = ctypes.c_int
        _STATE['alloc'] = rcutils.rcutils_get_default_allocator()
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
