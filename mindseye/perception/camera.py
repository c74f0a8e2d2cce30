"""The robot's camera as a pinhole model, and its form in the dataset (no simulator needed).

:class:`CameraModel` is the camera as MuJoCo renders it: it looks along its own -z axis with x to
the right and y up, and a pixel (i, j) covers [i, i + 1) x [j, j + 1) of the image plane measured
from the top-left corner. A dataset stores the same camera the way Foxglove and ROS do
(``foxglove.CameraCalibration`` and a frame on ``/tf``):

* the *optical frame* has x right, y down, z forward: ``R_optical = R_mujoco @ diag(1, -1, -1)``;
* pixel centres are at integer coordinates, so the principal point is ``((W - 1) / 2, (H - 1) / 2)``
  for a centred camera, half a pixel less than in our continuous coordinates.

:func:`calibration` and :func:`from_calibration` convert between the two exactly (up to rounding).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["OPTICAL_FLIP", "CameraModel", "calibration", "from_calibration", "quat_to_matrix", "matrix_to_quat"]

# Camera axes of MuJoCo (x right, y up, looking along -z) -> optical axes (x right, y down, z forward).
OPTICAL_FLIP = np.diag([1.0, -1.0, -1.0])


class CameraModel(NamedTuple):
    """A pinhole camera as MuJoCo renders it: it looks along its -z axis, x right, y up.

    Pixel coordinates (u, v) run right and down from the image's top-left corner, in pixels, with
    pixel (i, j) covering [i, i + 1) x [j, j + 1).
    """

    width: int
    height: int
    fovy: float  # degrees, vertical
    position: np.ndarray  # (3,) world [m]
    rotation: np.ndarray  # (3, 3) camera axes as columns, in world coordinates

    @property
    def focal(self) -> float:
        """Focal length [px] (square pixels: the same along u and v)."""
        return 0.5 * self.height / np.tan(np.radians(self.fovy) / 2)

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) -> pixel coordinates (N, 2)."""
        pc = (np.atleast_2d(points) - self.position) @ self.rotation  # (N, 3) in the camera frame
        depth = -pc[:, 2]
        u = self.width / 2 + self.focal * pc[:, 0] / depth
        v = self.height / 2 - self.focal * pc[:, 1] / depth
        return np.column_stack([u, v])

    def backproject_to_plane(self, uv: np.ndarray, z: float) -> np.ndarray:
        """Pixel coordinates (N, 2) -> world points (N, 3) on the horizontal plane at height ``z``."""
        uv = np.atleast_2d(uv)
        rays_c = np.column_stack(
            [(uv[:, 0] - self.width / 2) / self.focal, -(uv[:, 1] - self.height / 2) / self.focal, -np.ones(len(uv))]
        )
        rays = rays_c @ self.rotation.T
        s = (z - self.position[2]) / rays[:, 2]
        return self.position + s[:, None] * rays


class Calibration(NamedTuple):
    """The fields of ``foxglove.CameraCalibration`` we fill, and the optical frame's pose."""

    width: int
    height: int
    K: np.ndarray  # (9,) row-major 3x3 intrinsics, ROS pixel convention
    P: np.ndarray  # (12,) row-major 3x4 projection [K | 0]
    position: np.ndarray  # (3,) optical frame origin in the world [m]
    quaternion: np.ndarray  # (4,) optical frame orientation, w, x, y, z


def calibration(camera: CameraModel) -> Calibration:
    """The dataset form of ``camera``: intrinsics in the ROS convention, pose of the optical frame."""
    f = camera.focal
    cx, cy = camera.width / 2 - 0.5, camera.height / 2 - 0.5
    k = np.array([f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0])
    p = np.array([f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0])
    rotation = np.asarray(camera.rotation) @ OPTICAL_FLIP
    return Calibration(camera.width, camera.height, k, p, np.asarray(camera.position, float), matrix_to_quat(rotation))


def from_calibration(cal: Calibration) -> CameraModel:
    """The :class:`CameraModel` of a logged calibration (a centred, square-pixel pinhole)."""
    k = np.asarray(cal.K, float).reshape(3, 3)
    if (
        abs(k[0, 0] - k[1, 1]) > 1e-9 * k[1, 1]
        or abs(k[0, 2] - (cal.width / 2 - 0.5)) > 1e-9
        or abs(k[1, 2] - (cal.height / 2 - 0.5)) > 1e-9
    ):
        raise ValueError("only a centred camera with square pixels is supported")
    fovy = float(np.degrees(2 * np.arctan(0.5 * cal.height / k[1, 1])))
    rotation = quat_to_matrix(cal.quaternion) @ OPTICAL_FLIP  # OPTICAL_FLIP is its own inverse
    return CameraModel(int(cal.width), int(cal.height), fovy, np.asarray(cal.position, float), rotation)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z); (N, 3, 3) for quaternions (N, 4)."""
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )  # fmt: skip
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (3, 3) (Shepperd's method)."""
    m = np.asarray(m, float)
    t = np.trace(m)
    if t > 0:
        s = 2 * np.sqrt(1 + t)
        q = np.array([s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * np.sqrt(1 + m[i, i] - m[j, j] - m[k, k])
        q = np.empty(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = s / 4
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q
