"""Fast CDR encoders for the twin's large, per-tick messages (no rclpy import).

Building a ``geometry_msgs/PoseArray`` of 1000 poses from rclpy message objects
costs ~20 ms and serialising it again ~4 ms: more than a 100 Hz tick. These
functions write the same bytes (XCDR1, little endian, the encoding rclpy and
rosbag2 use) straight from numpy arrays in microseconds; the node publishes them
with ``Publisher.publish(bytes)`` and records them as they are. test_cdr.py checks
them against rclpy's serialize_message byte for byte (rclpy leaves alignment padding
uninitialised; ours is zero, and the test proves each differing byte is padding).
"""

from __future__ import annotations

import struct

import numpy as np

__all__ = ['pose_array_cdr', 'float64_multiarray_cdr']

_ENCAPSULATION = b'\x00\x01\x00\x00'      # CDR little endian, options 0


class _Writer:
    """Append-only CDR body with alignment relative to the body's start."""

    def __init__(self):
        self.parts: list[bytes] = []
        self.n = 0

    def _pad(self, align: int):
        r = self.n % align
        if r:
            self.parts.append(b'\x00' * (align - r))
            self.n += align - r

    def raw(self, b: bytes, align: int = 1):
        self._pad(align)
        self.parts.append(b)
        self.n += len(b)

    def u32(self, v: int):
        self.raw(struct.pack('<I', v), 4)

    def i32(self, v: int):
        self.raw(struct.pack('<i', v), 4)

    def string(self, s: str):
        data = s.encode('utf-8') + b'\x00'
        self.u32(len(data))
        self.raw(data)

    def f64_array(self, a: np.ndarray):
        self.raw(np.ascontiguousarray(a, dtype='<f8').tobytes(), 8)

    def header(self, t_ns: int, frame_id: str):
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        self.i32(sec)
        self.u32(nsec)
        self.string(frame_id)

    def bytes(self) -> bytes:
        return _ENCAPSULATION + b''.join(self.parts)


def pose_array_cdr(t_ns: int, frame_id: str, position_m: np.ndarray,
                   quaternion_xyzw: np.ndarray) -> bytes:
    """CDR of a PoseArray: position (K, 3) m and orientation (K, 4) (x, y, z, w)."""
    p = np.asarray(position_m, dtype=float).reshape(-1, 3)
    q = np.asarray(quaternion_xyzw, dtype=float).reshape(-1, 4)
    if p.shape[0] != q.shape[0]:
        raise ValueError(f'position has {p.shape[0]} rows but quaternion {q.shape[0]}')
    w = _Writer()
    w.header(t_ns, frame_id)
    w.u32(p.shape[0])
    if p.shape[0]:      # a sequence of structs aligns at its first double: none if empty
        w.f64_array(np.concatenate([p, q], axis=1))
    return w.bytes()


def float64_multiarray_cdr(data: np.ndarray, label: str = '') -> bytes:
    """CDR of a Float64MultiArray with one layout dimension (label, size = stride = K)."""
    d = np.asarray(data, dtype=float).ravel()
    w = _Writer()
    w.u32(1)                    # layout.dim: one MultiArrayDimension
    w.string(label)
    w.u32(d.size)               # size
    w.u32(d.size)               # stride
    w.u32(0)                    # layout.data_offset
    w.u32(d.size)
    w.f64_array(d)              # a double sequence aligns to 8 even when empty, as rclpy
    return w.bytes()
