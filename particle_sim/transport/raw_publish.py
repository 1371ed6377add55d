"""Publish a serialized message straight from a numpy buffer.

rclpy's ``publish(bytes)`` first copies the message into a ``std::string`` (a fresh 24 MB
allocation per 300k-particle frame) and holds the GIL throughout. :class:`RawPublisher` hands
the buffer's memory to ``rcl_publish_serialized_message`` through ctypes instead, which also
releases the GIL for the call.

The structs below are declared by hand, so the direct path is only taken where they are known
to hold: on the distributions they were written for (``WRITTEN_FOR``; the rcutils and rcl
headers of the Jazzy and Kilted wheels declare them identically), and after a probe of the
loaded librcutils fills one such struct and reads it back as expected. Anywhere else, or when
librcl cannot be found, it falls back to ``publish(bytes)`` and says why in one line: the bytes
on the wire are the same either way.
"""

import ctypes
import ctypes.util
import os
from typing import Callable, Optional

import numpy as np

from particle_sim.transport.distro import ros_distro

WRITTEN_FOR = ('jazzy', 'kilted')


class _Allocator(ctypes.Structure):
    """rcutils_allocator_t; unused by rmw for a publish, so left zero."""

    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _SerializedMessage(ctypes.Structure):
    """rcl_serialized_message_t (rcutils_uint8_array_t)."""

    _fields_ = [('buffer', ctypes.c_void_p), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


def _loaded_library(stem):
    """Path of the already-loaded shared library ``stem``.so* (rclpy loaded it), or None."""
    try:
        with open('/proc/self/maps') as maps:
            for line in maps:
                path = line.rsplit(None, 1)[-1]
                name = os.path.basename(path)
                if name == f'{stem}.so' or name.startswith(f'{stem}.so.'):
                    return path
    except OSError:
        pass
    return ctypes.util.find_library(stem[3:])


def layout_holds(struct=_SerializedMessage, capacity=24):
    """True when librcutils fills ``struct`` the way we read it: the probe of the layout.

    ``rcutils_uint8_array_init`` allocates ``capacity`` bytes with the default allocator; a
    field moved, added or resized shows up as a wrong length, capacity or allocator.
    """
    path = _loaded_library('librcutils')
    try:
        lib = ctypes.CDLL(path) if path else None
        get_allocator = lib.rcutils_get_default_allocator if lib else None
    except (OSError, AttributeError):
        return False
    if get_allocator is None:
        return False
    get_allocator.restype = _Allocator
    init, fini = lib.rcutils_uint8_array_init, lib.rcutils_uint8_array_fini
    init.argtypes = [ctypes.POINTER(struct), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
    init.restype = fini.restype = ctypes.c_int
    fini.argtypes = [ctypes.POINTER(struct)]
    alloc = get_allocator()
    msg = struct()
    if not alloc.allocate or init(ctypes.byref(msg), capacity, ctypes.byref(alloc)) != 0:
        return False
    try:
        fields = {name: getattr(msg, name, None) for name, _ in _SerializedMessage._fields_}
        return (bool(fields['buffer']) and fields['buffer_length'] == 0
                and fields['buffer_capacity'] == capacity
                and getattr(fields['allocator'], 'deallocate', None) == alloc.deallocate)
    finally:
        fini(ctypes.byref(msg))


def _rcl_publish_serialized():
    """(librcl's ``rcl_publish_serialized_message`` or None, why not: '' when found)."""
    distro = ros_distro()
    if distro not in WRITTEN_FOR:
        return None, (f'the direct rcl publish is written for {" and ".join(WRITTEN_FOR)}, '
                      f'this is {distro or "an unknown ROS distribution"}')
    path = _loaded_library('librcl')
    try:
        fn = ctypes.CDLL(path).rcl_publish_serialized_message if path else None
    except (OSError, AttributeError):
        fn = None
    if fn is None:
        return None, 'librcl (rcl_publish_serialized_message) was not found'
    if not layout_holds():
        return None, (f'librcutils on {distro} does not lay out rcutils_uint8_array_t as '
                      'the direct rcl publish declares it')
    fn.argtypes = [ctypes.c_void_p, ctypes.POINTER(_SerializedMessage), ctypes.c_void_p]
    fn.restype = ctypes.c_int
    return fn, ''


class RawPublisher:
    """Wraps an rclpy publisher; :meth:`publish` takes a contiguous uint8 numpy buffer.

    ``log(text)``, when given, gets one line if the direct path is off, saying why (the first
    RawPublisher of a process decides, the rest share the answer).
    """

    _fn = None
    _why = ''
    _looked = False

    def __init__(self, publisher, log: Optional[Callable[[str], None]] = None):
        self.publisher = publisher
        if not RawPublisher._looked:
            RawPublisher._fn, RawPublisher._why = _rcl_publish_serialized()
            RawPublisher._looked = True
        handle = getattr(publisher, 'handle', None)
        self._direct = RawPublisher._fn is not None and hasattr(handle, 'pointer')
        self.why_not = '' if self._direct else (
            RawPublisher._why or 'this rclpy publisher has no rcl handle pointer')
        if self.why_not and log is not None:
            log(f'{self.why_not}: publishing through rclpy publish(bytes) instead '
                '(same bytes, one more copy)')

    @classmethod
    def forget(cls):
        """Look again at the next construction (tests that change the distro)."""
        cls._fn, cls._why, cls._looked = None, '', False

    @property
    def direct(self):
        """True when messages go to rcl without a copy into Python bytes."""
        return self._direct

    def publish(self, buffer):
        """Send the CDR message in ``buffer`` (uint8, C-contiguous); raises RuntimeError."""
        buffer = np.ascontiguousarray(buffer, np.uint8)
        if not self._direct:
            self.publisher.publish(buffer.tobytes())
            return
        msg = _SerializedMessage(buffer.ctypes.data, buffer.nbytes, buffer.nbytes)
        handle = self.publisher.handle
        with handle:  # keeps the rcl publisher alive during the call
            rc = RawPublisher._fn(handle.pointer, ctypes.byref(msg), None)
        if rc != 0:
            raise RuntimeError(f'rcl_publish_serialized_message failed with code {rc} on '
                               f'{self.publisher.topic_name}')
