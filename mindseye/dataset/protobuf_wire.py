"""Protobuf messages encoded on the wire by hand, for the writer's hot path: a ``/tf``
``foxglove.FrameTransforms`` and a ``foxglove.RawImage``.

Protobuf's message objects cost a few microseconds a control step (thousands of steps a second) and
copy an image's pixels several times; these functions write the same bytes as
``SerializeToString()`` (``tests/dataset/test_dataset.py`` compares them).
"""

from __future__ import annotations

import numpy as np

from mindseye.dataset.format import WORLD_FRAME

__all__ = ["frame_heads", "pose_fields", "raw_image", "tf_message"]

# A /tf message is encoded here, not through protobuf's message objects (a few microseconds a control
# step, thousands of steps a second): the same bytes as ``FrameTransforms.SerializeToString()``
# (``tests/dataset/test_dataset.py``). proto3 leaves out a double whose bits are all zero (0.0, not
# -0.0) and a zero integer; a set submessage is written even when empty; fields go in number order.
_VECTOR = np.dtype([(name, kind) for axis in "xyz" for name, kind in (("t" + axis, "u1"), (axis, "<f8"))])  # tag, value
_QUATERNION = np.dtype([(name, kind) for axis in "xyzw" for name, kind in (("t" + axis, "u1"), (axis, "<f8"))])
_DOUBLE_TAGS = (b"\x09", b"\x11", b"\x19", b"\x21")  # fields 1-4, 64-bit


def _varint(n: int) -> bytes:
    out = bytearray()
    while n > 0x7F:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _field(tag: bytes, body: bytes) -> bytes:
    """A length-delimited field: its tag, the body's length and the body."""
    return tag + _varint(len(body)) + body


def _doubles(values: np.ndarray) -> bytes:
    """The body of a message of double fields 1, 2, ... holding ``values``, the zero ones left out."""
    return b"".join(tag + v.tobytes() for tag, v in zip(_DOUBLE_TAGS, values) if v.view(np.uint64) != 0)


def pose_fields(position: np.ndarray, quaternion_wxyz: np.ndarray) -> list[bytes]:
    """Fields 4 and 5 of a FrameTransform (translation, rotation x, y, z, w) for each of T poses
    ((T, 3), (T, 4)): rows without a zero double in one vectorised pass, the others one by one."""
    position = np.asarray(position, "<f8").reshape(-1, 3)
    rotation = np.asarray(quaternion_wxyz, "<f8").reshape(-1, 4)[:, [1, 2, 3, 0]]  # foxglove orders x, y, z, w
    full = (position.view(np.uint64) != 0).all(axis=1) & (rotation.view(np.uint64) != 0).all(axis=1)
    vec, quat = np.zeros(len(position), _VECTOR), np.zeros(len(position), _QUATERNION)
    for i, axis in enumerate("xyz"):
        vec["t" + axis], vec[axis] = _DOUBLE_TAGS[i][0], position[:, i]
    for i, axis in enumerate("xyzw"):
        quat["t" + axis], quat[axis] = _DOUBLE_TAGS[i][0], rotation[:, i]
    vec_bytes, quat_bytes = vec.tobytes(), quat.tobytes()
    head_v, head_q = b"\x22" + _varint(_VECTOR.itemsize), b"\x2a" + _varint(_QUATERNION.itemsize)
    out = []
    for k in range(len(position)):
        if full[k]:
            v = vec_bytes[k * _VECTOR.itemsize : (k + 1) * _VECTOR.itemsize]
            q = quat_bytes[k * _QUATERNION.itemsize : (k + 1) * _QUATERNION.itemsize]
            out.append(head_v + v + head_q + q)
        else:
            out.append(_field(b"\x22", _doubles(position[k])) + _field(b"\x2a", _doubles(rotation[k])))
    return out


def _timestamp_field(ns: int) -> bytes:
    """Field 1 of a FrameTransform: its google.protobuf.Timestamp."""
    seconds, nanos = divmod(ns, 10**9)
    return _field(b"\x0a", (b"\x08" + _varint(seconds) if seconds else b"") + (b"\x10" + _varint(nanos) if nanos else b""))


def frame_heads(names: tuple[str, ...]) -> list[bytes]:
    """Fields 2 and 3 of each frame's FrameTransform (parent and child frame ids)."""
    world = WORLD_FRAME.encode()
    return [_field(b"\x12", world) + (_field(b"\x1a", name.encode()) if name else b"") for name in names]


def tf_message(ns: int, heads: list[bytes], poses: list[bytes]) -> bytes:
    """One FrameTransforms message: a transform per frame (field 1 each), all stamped ``ns``."""
    stamp = _timestamp_field(ns)
    return b"".join(_field(b"\x0a", stamp + head + pose) for head, pose in zip(heads, poses))


def raw_image(ns: int, frame_id: str, rgb: np.ndarray) -> bytes:
    """A ``foxglove.RawImage`` rgb8 message of an image (H, W, 3), encoded here (protobuf's objects
    copy the pixels several times, about a fifth of a millisecond a frame): the same bytes as
    ``RawImage(...).SerializeToString()``, fields in number order, zero ones left out."""
    h, w, _ = rgb.shape
    # numpy's stubs declare ndarray's buffer protocol (__buffer__) only for Python >= 3.12
    pixels = memoryview(np.ascontiguousarray(rgb, dtype=np.uint8).reshape(-1))  # type: ignore[arg-type]
    fixed = b"".join(tag + int(v).to_bytes(4, "little") for tag, v in ((b"\x15", w), (b"\x1d", h)) if v)
    step = b"\x2d" + (3 * w).to_bytes(4, "little") if w else b""
    head = _timestamp_field(ns) + fixed + _field(b"\x22", b"rgb8") + step
    data = (b"\x32" + _varint(len(pixels))) if len(pixels) else b""
    frame = _field(b"\x3a", frame_id.encode()) if frame_id else b""
    return b"".join((head, data, pixels, frame))
