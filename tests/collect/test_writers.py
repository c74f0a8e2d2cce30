"""The fast writing path (the Rust foxglove-sdk writer, raw images in zstd chunks, the messages
encoded on the wire) against the previous one (the pure-Python mcap writer, PNG images) on the same rollout."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from mindseye.collect.exploration.icub_tool import Infant, RolloutContext, rollout
from mindseye.collect.sim.icub_tool import POSTURES
from mindseye.config.collect import CollectConfig
from mindseye.dataset.reader import Dataset
from mindseye.dataset.tables import write_config, write_index, write_info
from mindseye.dataset.writer import RotatingShardWriter

pytestmark = pytest.mark.slow

THETA = np.r_[np.array(POSTURES["large_gap"]) + (0.0, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0), np.random.default_rng(3).normal(0, 30, 28)]


def _collect(scene, root, library: str, image_format: str):
    """The same babbling rollout and experience rollout (10 Hz images) into a dataset at ``root``."""
    c = CollectConfig()
    root.mkdir()
    writer = RotatingShardWriter(root, "icub_tool", 0, image_format, 100, 0, 100, camera=scene.camera_model(), library=library)
    infant = Infant(0, ("pull", "touch"), np.random.SeedSequence(0))
    ctx = RolloutContext(scene, c.dmp, c.exploration, c.events, c.pc_map, writer.begin_episode, infant)
    for rate, phase in ((0.0, "babbling"), (10.0, "experience")):
        scene.reset("tool_behind_toy")
        rollout(ctx, THETA, rate, None, {"phase": phase, "posture": "tool_behind_toy"})
    rows = writer.close()
    write_info(root, "icub_tool", image_format)
    write_config(root, "")
    write_index(root, rows, "icub_tool")
    return rows


def _messages(path):
    """Every message as the plain mcap reader gives it, decoded (protobuf by its decoder, JSON)."""
    protobuf = DecoderFactory()
    out = []
    with open(path, "rb") as f:
        for s, c, m in make_reader(f).iter_messages():
            is_proto = c.message_encoding == "protobuf"
            decoded = protobuf.decoder_for(c.message_encoding, s)(m.data) if is_proto else json.loads(m.data)
            out.append((s.name, c.topic, m.log_time, m.publish_time, m.data, decoded))
    return out


@pytest.fixture(scope="module")
def written(small_scene, tmp_path_factory):
    out = {}
    for library, fmt in (("mcap", "png"), ("foxglove_sdk", "png"), ("foxglove_sdk", "raw")):
        root = tmp_path_factory.mktemp(f"{library}-{fmt}")
        rows = _collect(small_scene, root / "icub_tool", library, fmt)
        out[library, fmt] = (root / "icub_tool", rows)
    return out


def test_the_rust_writer_writes_the_same_messages_as_the_python_writer(written):
    (old, old_rows), (new, new_rows) = written["mcap", "png"], written["foxglove_sdk", "png"]
    assert [r["file"] for r in old_rows] == [r["file"] for r in new_rows]
    a, b = _messages(old / old_rows[0]["file"]), _messages(new / new_rows[0]["file"])
    assert len(a) == len(b) > 2 * 101
    for x, y in zip(a, b):
        assert x[:5] == y[:5]  # schema, topic, log and publish time, and the serialized bytes
    with open(old / old_rows[0]["file"], "rb") as f, open(new / new_rows[0]["file"], "rb") as g:

        def channels(summary):
            out = {}
            for c in summary.channels.values():
                schema = summary.schemas[c.schema_id]
                out[c.topic] = (c.message_encoding, schema.encoding, schema.data)
            return out

        assert channels(make_reader(f).get_summary()) == channels(make_reader(g).get_summary())
        assert list(make_reader(f).iter_metadata()) == list(make_reader(g).iter_metadata())


def test_raw_images_decode_to_the_png_images_and_everything_else_is_equal(written):
    (old, _), (new, _) = written["mcap", "png"], written["foxglove_sdk", "raw"]
    a, b = Dataset(old), Dataset(new)
    assert len(a) == len(b) == 2
    for x, y in zip(a.episodes(), b.episodes()):
        assert x.images.shape[0] in (2, 21) and x.images.shape == y.images.shape
        np.testing.assert_array_equal(x.images, y.images)
        np.testing.assert_array_equal(x.image_time, y.image_time)
        for k in x.joints:
            np.testing.assert_array_equal(x.joints[k], y.joints[k])
        assert x.poses.keys() == y.poses.keys()
        for frame in x.poses:
            for u, v in zip(x.poses[frame], y.poses[frame]):
                np.testing.assert_array_equal(u, v)
        assert x.records == y.records and x.camera is not None
        np.testing.assert_array_equal(x.camera.rotation, y.camera.rotation)
        assert {k: v for k, v in x.meta.items() if k != "n_images"} == {k: v for k, v in y.meta.items() if k != "n_images"}
    # the plain reader's protobuf decoder reads the raw images as foxglove.RawImage rgb8
    raw = [d for name, topic, *_, d in _messages(new / b.files[0]) if topic == "/camera/image"]
    assert raw and all(m.encoding == "rgb8" and m.step == 3 * m.width for m in raw)


def test_tf_messages_serialize_as_fresh_protobufs(tmp_path):
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
    from google.protobuf.timestamp_pb2 import Timestamp

    from mindseye.dataset.writer import ShardWriter

    shard = ShardWriter(tmp_path / "s.mcap")
    rec = shard.begin_episode(0)
    rng = np.random.default_rng(0)
    sent = []
    for k in range(5):  # zeros too: proto3 leaves them out either way
        frames = {"toy": (rng.normal(size=3), rng.normal(size=4)), "tool_tip": (np.zeros(3), np.array([1.0, 0, 0, 0]))}
        rec.poses(0.1 * k, frames)
        sent.append((rec.last_ns, frames))
    rec.end("none")
    shard.close()
    got = [(m, d) for name, topic, _, _, m, d in _messages(tmp_path / "s.mcap") if topic == "/tf"]
    assert len(got) == 5
    for (data, msg), (ns, frames) in zip(got, sent):
        assert msg.DESCRIPTOR.full_name == "foxglove.FrameTransforms"
        fresh = FrameTransforms(
            transforms=[
                FrameTransform(
                    timestamp=Timestamp(seconds=ns // 10**9, nanos=ns % 10**9),
                    parent_frame_id="world",
                    child_frame_id=name,
                    translation=Vector3(x=p[0], y=p[1], z=p[2]),
                    rotation=Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]),
                )
                for name, (p, q) in frames.items()
            ]
        )
        assert data == fresh.SerializeToString()


def _per_step(rec, times, names, position, velocity, target, poses, images=None):
    """Today's encoder: the per-step calls a rollout made while it ran, one control step at a time."""
    for k, t in enumerate(times):
        rec.joint_state(float(t), names, position[k], velocity[k], target[k])
        rec.poses(float(t), {name: (p[k], q[k]) for name, (p, q) in poses.items()})
        if images and k in images:
            rec.image(float(t), images[k])


@pytest.mark.parametrize("validate", [False, True])
def test_rollouts_written_in_one_pass_are_byte_identical_to_step_by_step(small_scene, tmp_path, monkeypatch, validate):
    from mindseye.dataset.writer import EpisodeRecorder

    def shard(name):
        c = CollectConfig()
        (tmp_path / name).mkdir()
        camera = small_scene.camera_model()
        writer = RotatingShardWriter(tmp_path / name, "icub_tool", 0, "raw", 100, 0, 100, camera=camera, validate=validate)
        infant = Infant(0, ("pull",), np.random.SeedSequence(0))
        ctx = RolloutContext(small_scene, c.dmp, c.exploration, c.events, c.pc_map, writer.begin_episode, infant)
        for rate in (0.0, 10.0, 25.0):  # first and last frame, the experience rate, a frame every other step
            small_scene.reset("tool_behind_toy")
            rollout(ctx, THETA, rate, "pull", {"phase": "babbling", "posture": "tool_behind_toy"})
        rows = writer.close()
        return (tmp_path / name / rows[0]["file"]).read_bytes(), rows

    batch, rows = shard("batch")
    monkeypatch.setattr(EpisodeRecorder, "steps", _per_step)
    step_by_step, rows_before = shard("step_by_step")
    assert [r["n_joint_states"] for r in rows] == [r["n_joint_states"] for r in rows_before]
    assert rows[-1]["n_images"] > rows[1]["n_images"] > rows[0]["n_images"] == 2
    assert batch == step_by_step


def test_a_step_trace_holds_what_the_scene_getters_give(small_scene):
    small_scene.reset("small_gap")
    small_scene.set_arm_target(np.array(POSTURES["large_gap"]))
    small_scene.step(40)  # moving: velocities and tool orientation change
    trace = small_scene.new_trace(3)
    target = np.arange(7.0)
    small_scene.trace(trace, 1, target)
    small_scene.step(5)  # the trace holds copies, not views of MuJoCo's arrays
    rows = trace.rows(2)
    small_scene.reset("small_gap")
    small_scene.set_arm_target(np.array(POSTURES["large_gap"]))
    small_scene.step(40)
    toy, tip = small_scene.toy_pose(), small_scene.tool_tip_pose()
    np.testing.assert_array_equal(rows.arm_position[1], small_scene.arm_qpos())
    np.testing.assert_array_equal(rows.arm_velocity[1], small_scene.arm_qvel())
    np.testing.assert_array_equal(rows.arm_target[1], target)
    assert np.abs(rows.arm_velocity[1]).max() > 0.01
    for got, want in ((rows.toy_position, toy.position), (rows.toy_quaternion, toy.quaternion)):
        np.testing.assert_array_equal(got[1], want)
    for got, want in ((rows.tool_position, tip.position), (rows.tool_quaternion, tip.quaternion)):
        np.testing.assert_array_equal(got[1], want)
    assert not rows.arm_position[0].any() and len(rows.tool_quaternion) == 2
