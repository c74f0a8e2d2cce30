"""Tool-toy distances in numpy against MuJoCo's own on a tiny inline model, and closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.perception.camera import matrix_to_quat
from mindseye.scenes.geometry import (
    Cylinder,
    ToolShape,
    box_cylinder_distance,
    closest_approach,
    project_to_cylinder,
    segment_cylinder_distance,
)

TOOL = ToolShape(0.22, 0.008, (0.012, 0.06, 0.02))
TOY = Cylinder(np.array([0.42, -0.10]), 0.03, 0.58, 0.63)

# The rake as the scene builds it, but in the frame of its tip (box at the origin, handle along +x).
MJCF = """
<mujoco><worldbody>
  <body name="tool" mocap="true">
    <geom name="tip" type="box" size="0.012 0.06 0.02" contype="0" conaffinity="0"/>
    <geom name="handle" type="capsule" fromto="0.232 0 0 0.012 0 0" size="0.008" contype="0" conaffinity="0"/>
  </body>
  <body pos="0.42 -0.1 0.605"><geom name="toy" type="cylinder" size="0.03 0.025" contype="0" conaffinity="0"/></body>
</worldbody></mujoco>
"""


def test_closed_forms():
    # A point beside the cylinder, above it, and inside it.
    p = np.array([[0.52, -0.10, 0.60], [0.42, -0.10, 0.70], [0.43, -0.10, 0.60]])
    np.testing.assert_allclose(project_to_cylinder(p, TOY), [[0.45, -0.10, 0.60], [0.42, -0.10, 0.63], p[2]], atol=1e-15)
    # A vertical segment 5 cm beside the surface; a horizontal one 2 cm above the top.
    a, b = np.array([[0.50, -0.10, 0.50], [0.30, -0.10, 0.65]]), np.array([[0.50, -0.10, 0.70], [0.60, -0.10, 0.65]])
    np.testing.assert_allclose(segment_cylinder_distance(a, b, TOY), [0.05, 0.02], atol=1e-12)
    # An axis-aligned box whose face is 1 cm from the side of the cylinder.
    box = box_cylinder_distance(
        np.array([[0.42 + 0.03 + 0.01 + 0.012, -0.10, 0.60]]), np.eye(3)[None], np.array(TOOL.tip_half), TOY
    )
    assert box[0] == pytest.approx(0.01, abs=1e-9)


def test_agrees_with_mujoco_on_random_poses():
    mujoco = pytest.importorskip("mujoco")  # the reference only: the module under test needs no simulator
    model = mujoco.MjModel.from_xml_string(MJCF)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    tip, handle, toy = (model.geom(n).id for n in ("tip", "handle", "toy"))
    positions, quats, expected = [], [], []
    for _ in range(400):
        pos = np.array([0.42, -0.10, 0.605]) + rng.uniform(-0.12, 0.12, 3)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        data.mocap_pos[0], data.mocap_quat[0] = pos, quat
        mujoco.mj_forward(model, data)
        d = min(mujoco.mj_geomDistance(model, data, g, toy, 0.2, None) for g in (tip, handle))
        positions.append(pos)
        quats.append(matrix_to_quat(data.xmat[1].reshape(3, 3)))
        expected.append(d)
    got = np.array([closest_approach(p[None], q[None], TOOL, TOY, cap=0.2) for p, q in zip(positions, quats)])
    expected = np.array(expected)
    # Over a whole track, only the closest pose is computed exactly: it is the track's minimum.
    order = np.argsort(expected)[::-1]  # farthest first, so the closest is late in the track
    track = closest_approach(np.array(positions)[order], np.array(quats)[order], TOOL, TOY, cap=0.2)
    assert track == pytest.approx(max(expected.min(), 0.0), abs=2e-7)
    apart = expected > 0
    assert apart.sum() > 300 and (~apart).sum() > 20  # both cases are exercised
    np.testing.assert_allclose(got[apart], expected[apart], atol=2e-7)  # far below the 1 mm contact margin
    assert (got[~apart] < 1e-9).all()  # overlapping: 0 (MuJoCo gives the negative depth)


def test_far_poses_are_capped_without_work(monkeypatch):
    import mindseye.scenes.geometry as geometry

    def no_work(*args, **kwargs):
        raise AssertionError("an exact distance was computed for a pose its bounds rule out")

    import mindseye.scenes.geometry_native as native

    monkeypatch.setattr(geometry, "box_cylinder_distance", no_work)
    monkeypatch.setattr(geometry, "segment_cylinder_distance", no_work)
    monkeypatch.setattr(native, "blade_solve", no_work)
    monkeypatch.setattr(native, "handle_solve", no_work)
    far = np.array([[2.0, 2.0, 2.0]])
    for path in (geometry.closest_approach_reference, geometry._closest_approach_native):
        assert path(far, np.array([[1.0, 0, 0, 0]]), TOOL, TOY, cap=0.2) == 0.2


def test_segment_distance_against_dense_sampling():
    """The bracketing search against 200,001 points along each segment, and its tolerance in the
    parameter: it never reports less than the true minimum, nor more than a dense sampling does."""
    rng = np.random.default_rng(5)
    a = rng.uniform(-0.08, 0.08, (60, 3)) + [0.42, -0.10, 0.60]
    b = a + rng.normal(0.0, 0.1, (60, 3))
    got = segment_cylinder_distance(a, b, TOY)
    s = np.linspace(0.0, 1.0, 200_001)[:, None]
    dense = np.array([np.linalg.norm(p - project_to_cylinder(p, TOY), axis=1).min() for p in (a[:, None] + s * (b - a)[:, None])])
    assert (got <= dense + 1e-15).all() and (got >= dense - 1e-9).all()
    assert (got == 0).sum() >= 3 and (got > 0.01).sum() >= 20  # crossing segments and clear ones both exercised
