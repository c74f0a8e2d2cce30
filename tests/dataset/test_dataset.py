"""The episode dataset: what the writer wrote, the reader returns equal, one episode at a time."""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest

from mindseye.dataset import CHANNELS, FORMAT_VERSION, Dataset, ShardWriter, write_index, write_info, write_table
from mindseye.dataset.format import index_schema
from mindseye.errors import DatasetError, FormatVersionError
from mindseye.perception.camera import CameraModel, matrix_to_quat, quat_to_matrix

JOINTS = ("a", "b", "c")
SCENE = "icub_tool"


def _camera() -> CameraModel:
    rot = quat_to_matrix(np.array([0.3, -0.5, 0.7, 0.4]))
    return CameraModel(16, 12, 55.0, np.array([0.1, -0.2, 0.9]), rot)


def _episode_data(rng: np.random.Generator, n: int = 5) -> dict:
    return {
        "images": rng.integers(0, 256, (n, 12, 16, 3), dtype=np.uint8),
        "position": rng.normal(size=(n, 3)),
        "velocity": rng.normal(size=(n, 3)),
        "target": rng.normal(size=(n, 3)),
        "toy": rng.normal(size=(n, 3)),
        "quat": _unit(rng.normal(size=(n, 4))),
    }


def _unit(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _write(root, image_format, episodes: list[dict], per_shard: int = 2, shuffle: bool = False, camera=None) -> list[dict]:
    write_info(root, SCENE, image_format)
    rows = []
    for s in range(0, len(episodes), per_shard):
        shard = ShardWriter(root / f"shard-{s // per_shard:04d}.mcap", image_format, camera=camera, validate=True)
        for i in range(s, min(s + per_shard, len(episodes))):
            e = episodes[i]
            rec = shard.begin_episode(i, scene=SCENE, individual=i % 2, phase="babbling", skill="dmp", posture=f"p{i}")
            rec.record("action", 0.0, {"kind": "dmp", "theta": e["target"][0], "y0": e["position"][0], "duration": 1.5})
            for k in range(len(e["images"])):
                t = 0.1 * k
                rec.joint_state(t, JOINTS, e["position"][k], e["velocity"][k], e["target"][k])
                rec.poses(t, {"toy": (e["toy"][k], e["quat"][k]), "hand": (-e["toy"][k], e["quat"][k])})
                rec.image(t, e["images"][k])
            rec.end("none", toy_dx=float(i))
        rows += shard.close()
    write_index(root, list(reversed(rows)) if shuffle else rows, SCENE)
    return rows


@pytest.mark.parametrize("image_format", ["png", "raw"])
def test_round_trip_is_exact(tmp_path, image_format):
    rng = np.random.default_rng(0)
    episodes = [_episode_data(rng) for _ in range(5)]
    _write(tmp_path, image_format, episodes)
    ds = Dataset(tmp_path)
    assert len(ds) == 5 and ds.files == ["shard-0000.mcap", "shard-0001.mcap", "shard-0002.mcap"]
    got = list(ds.episodes())
    for i, (e, ep) in enumerate(zip(episodes, got)):
        assert ep.meta["episode_id"] == i and ep.meta["posture"] == f"p{i}" and ep.meta["toy_dx"] == i
        assert ep.meta["detected_event"] is None  # declared columns nobody filled are null
        assert ep.images.dtype == np.uint8
        np.testing.assert_array_equal(ep.images, e["images"])  # bit-exact for PNG and raw
        np.testing.assert_allclose(ep.image_time, 0.1 * np.arange(5), atol=1e-9)
        for key in ("position", "velocity", "target"):
            np.testing.assert_array_equal(ep.joints[key], e[key])
        np.testing.assert_array_equal(ep.poses["toy"].position, e["toy"])
        np.testing.assert_array_equal(ep.poses["toy"].quaternion, e["quat"])
        np.testing.assert_array_equal(ep.poses["hand"].position, -e["toy"])
        np.testing.assert_array_equal(ep.record("action")["theta"], e["target"][0])
        assert ep.camera is None  # written without a camera
    # Random access returns the same as streaming, and only that episode's messages.
    one = ds.episode(3)
    np.testing.assert_array_equal(one.images, episodes[3]["images"])
    assert len(one.joints["time"]) == 5


def test_the_camera_round_trips_through_its_calibration(tmp_path):
    camera = _camera()
    _write(tmp_path, "png", [_episode_data(np.random.default_rng(5), 2)], camera=camera)
    ep = Dataset(tmp_path).episode(0)
    got = ep.camera
    assert (got.width, got.height) == (16, 12) and got.fovy == pytest.approx(55.0, abs=1e-12)
    np.testing.assert_allclose(got.position, camera.position, atol=1e-15)
    np.testing.assert_allclose(got.rotation, camera.rotation, atol=1e-12)
    points = np.array([[0.4, -0.1, 0.6], [0.5, 0.1, 0.58]])
    np.testing.assert_allclose(got.project(points), camera.project(points), atol=1e-9)
    assert set(ep.poses) == {"toy", "hand", "camera"} and len(ep.poses["camera"].time) == 1


def test_the_calibration_follows_the_ros_convention():
    """Projecting with the logged K and optical-frame pose, as ROS and Foxglove do, lands on the same
    pixel as our model, half a pixel up and left (their pixel centres are at integers)."""
    from mindseye.perception.camera import calibration

    camera = _camera()
    cal = calibration(camera)
    k = cal.K.reshape(3, 3)
    optical = quat_to_matrix(cal.quaternion)  # optical axes in the world: x right, y down, z forward
    local = np.array([[0.05, 0.02, -0.5], [-0.1, -0.03, -0.8]])  # in MuJoCo's camera frame: in front is -z
    points = camera.position + local @ camera.rotation.T  # (N, 3) world
    in_camera = (points - cal.position) @ optical  # (N, 3) in the optical frame
    assert (in_camera[:, 2] > 0).all()
    pixels = (in_camera @ k.T)[:, :2] / in_camera[:, 2:]
    np.testing.assert_allclose(pixels, camera.project(points) - 0.5, atol=1e-9)


def test_quaternion_conversion_round_trips():
    rng = np.random.default_rng(6)
    for q in _unit(rng.normal(size=(50, 4))):
        q = q if q[0] >= 0 else -q
        np.testing.assert_allclose(matrix_to_quat(quat_to_matrix(q)), q, atol=1e-12)
        m = quat_to_matrix(q)
        np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)


def test_streaming_is_lazy_and_filtered(tmp_path):
    rng = np.random.default_rng(1)
    _write(tmp_path, "png", [_episode_data(rng) for _ in range(4)])
    ds = Dataset(tmp_path)
    decoded = []
    read = ds._read
    ds._read = lambda reader, row: decoded.append(row["episode_id"]) or read(reader, row)  # count decodes
    it = ds.episodes(where=lambda r: r["individual"] == 1)
    assert decoded == []
    first = next(it)
    assert first.meta["episode_id"] == 1 and decoded == [1]  # only the episode asked for was decoded
    assert [e.meta["episode_id"] for e in it] == [3] and decoded == [1, 3]


def test_files_are_final_and_the_index_is_sorted_and_declared(tmp_path):
    rng = np.random.default_rng(2)
    _write(tmp_path, "png", [_episode_data(rng, 2) for _ in range(3)], shuffle=True)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["index.parquet", "info.json", "shard-0000.mcap", "shard-0001.mcap"]  # no *.tmp left behind
    ds = Dataset(tmp_path)
    assert [r["episode_id"] for r in ds.rows] == [0, 1, 2]
    assert ds.index.schema.equals(index_schema(SCENE))  # every declared column, in order, typed
    spans = [(r["start_ns"], r["end_ns"]) for r in ds.rows]
    assert all(a[1] < b[0] for a, b in zip(spans, spans[1:]))  # disjoint log-time spans


def test_an_undeclared_column_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"icub_tool index: undeclared column 'colour'"):
        write_index(tmp_path, [{"episode_id": 0, "colour": "red"}], SCENE)
    with pytest.raises(KeyError, match="unknown scene 'kitchen'"):
        write_index(tmp_path, [{"episode_id": 0}], "kitchen")


def test_json_messages_are_validated_in_debug_mode(tmp_path):
    import json

    from mcap.reader import make_reader

    shard = ShardWriter(tmp_path / "s.mcap", validate=True)
    rec = shard.begin_episode(0, scene=SCENE, individual=0, phase="babbling", skill="dmp")
    action = {"kind": "dmp", "theta": [0.1] * 35, "y0": [0.0] * 7, "duration": 2.0}
    outcome = {"label": "pull", "true_event": "pull", "reward": 0.5, "toy_displacement": [0.01, -0.02, 0.0],
               "min_tool_toy_distance": 0.003, "contact": True}  # fmt: skip
    rec.record("action", 0.0, action)  # valid messages are written ...
    with pytest.raises(jsonschema.ValidationError):
        rec.record("action", 0.0, {"kind": "test"})  # ... and invalid ones refused, not written
    with pytest.raises(jsonschema.ValidationError):
        rec.record("outcome", 0.0, outcome | {"label": "pulled"})  # not one of the labels
    rec.record("outcome", 0.5, outcome)
    rec.end("none")
    shard.close()
    with open(tmp_path / "s.mcap", "rb") as f:
        written = [(c.topic, json.loads(m.data)) for _, c, m in make_reader(f).iter_messages(topics=["/action", "/outcome"])]
    assert written == [("/action", action), ("/outcome", outcome)]


def test_plain_mcap_reader_decodes_with_protobuf(tmp_path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    rng = np.random.default_rng(3)
    _write(tmp_path, "png", [_episode_data(rng, 3)], camera=_camera())
    with open(tmp_path / "shard-0000.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        seen = {}
        for _, channel, _message, decoded in reader.iter_decoded_messages(topics=["/camera/image", "/tf", "/camera/calibration"]):
            seen.setdefault(channel.topic, []).append(decoded)
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert seen["/camera/image"][0].format == "png" and len(seen["/camera/image"]) == 3
    assert [t.child_frame_id for t in seen["/tf"][0].transforms] == ["camera"]
    first = seen["/tf"][1].transforms
    assert [f.child_frame_id for f in first] == ["toy", "hand"] and first[0].parent_frame_id == "world"
    (calib,) = seen["/camera/calibration"]
    assert calib.frame_id == "camera" and (calib.width, calib.height) == (16, 12) and calib.K[2] == 7.5
    assert metadata["mindseye"]["format_version"] == str(FORMAT_VERSION)
    schemas = {s.name: s.encoding for s in summary.schemas.values()}
    assert schemas["foxglove.CompressedImage"] == "protobuf" and schemas["foxglove.CameraCalibration"] == "protobuf"
    assert schemas["mindseye.JointState"] == "jsonschema"
    embedded = json.loads(next(s.data for s in summary.schemas.values() if s.name == "mindseye.JointState"))
    assert embedded == CHANNELS["joint_states"].json_schema


def test_truncated_and_corrupt_files_are_named(tmp_path):
    rng = np.random.default_rng(4)
    _write(tmp_path, "png", [_episode_data(rng) for _ in range(2)])
    path = tmp_path / "shard-0000.mcap"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match=r"shard-0000\.mcap: corrupt or truncated MCAP file"):
        list(Dataset(tmp_path).episodes())
    path.write_bytes(b"not an mcap file at all" * 10)
    with pytest.raises(DatasetError, match=r"shard-0000\.mcap: corrupt or truncated MCAP file \(InvalidMagic"):
        Dataset(tmp_path).episode(0)
    # Corrupt chunk data behind an intact summary.
    damaged = bytearray(data)
    damaged[400:460] = b"\x00" * 60
    path.write_bytes(bytes(damaged))
    with pytest.raises(DatasetError, match=r"shard-0000\.mcap: corrupt"):
        list(Dataset(tmp_path).episodes())
    path.unlink()
    with pytest.raises(DatasetError, match=r"shard-0000\.mcap: MCAP file listed in the index is missing$"):
        list(Dataset(tmp_path).episodes())


def test_missing_index_and_folder(tmp_path):
    with pytest.raises(DatasetError, match=r"no index\.parquet \(not a dataset, or its collection did not finish\)$"):
        Dataset(tmp_path)
    with pytest.raises(DatasetError, match=r"nowhere: no such dataset folder$"):
        Dataset(tmp_path / "nowhere")
    write_info(tmp_path, SCENE, "png")
    (tmp_path / "index.parquet").write_bytes(b"PAR1garbage")
    with pytest.raises(DatasetError, match=r"index\.parquet: unreadable Parquet index"):
        Dataset(tmp_path)


def test_another_format_version_is_refused_naming_both(tmp_path):
    _write(tmp_path, "png", [_episode_data(np.random.default_rng(7), 1)])
    info = json.loads((tmp_path / "info.json").read_text())
    (tmp_path / "info.json").write_text(json.dumps(info | {"format_version": FORMAT_VERSION + 1}))
    with pytest.raises(
        FormatVersionError, match=rf"dataset format {FORMAT_VERSION + 1}; this mindseye reads format {FORMAT_VERSION}$"
    ):
        Dataset(tmp_path)
    (tmp_path / "info.json").unlink()  # a dataset of format 1 had none
    with pytest.raises(FormatVersionError, match=rf"dataset format 1 .*this mindseye reads format {FORMAT_VERSION}"):
        Dataset(tmp_path)


def test_side_tables_are_read_through_the_dataset(tmp_path):
    _write(tmp_path, "png", [_episode_data(np.random.default_rng(8), 1)])
    write_info(tmp_path, SCENE, "png", side_tables=("skills",))
    skill = {"individual": 0, "neuron": 0, "event": "pull", "dmp_params": [0.5] * 35, "converged": True}
    write_table(tmp_path, "skills", [skill])
    (row,) = Dataset(tmp_path).table("skills")
    assert {k: row[k] for k in skill} == skill and row["posture"] is None
    with pytest.raises(ValueError, match="side table skills: undeclared column 'speed'"):
        write_table(tmp_path, "skills", [skill | {"speed": 1.0}])


def test_an_unfinished_episode_is_kept_as_failed(tmp_path):
    write_info(tmp_path, SCENE, "png")
    shard = ShardWriter(tmp_path / "shard-0000.mcap")
    rec = shard.begin_episode(0, scene=SCENE, individual=0, phase="babbling", skill="dmp")
    rec.joint_state(0.0, JOINTS, np.zeros(3), np.zeros(3), np.ones(3))
    rows = shard.close()  # e.g. an exception escaped the rollout
    write_index(tmp_path, rows, SCENE)
    ep = Dataset(tmp_path).episode(0)
    assert ep.meta["failed"] and ep.meta["outcome"] == "failed" and ep.meta["error"] == "episode not ended"
    np.testing.assert_array_equal(ep.joints["target"], [[1, 1, 1]])


def test_times_outside_the_episode_slot_are_refused(tmp_path):
    shard = ShardWriter(tmp_path / "s.mcap")
    rec = shard.begin_episode(0, scene=SCENE, individual=0, phase="x", skill="y")
    with pytest.raises(ValueError, match="outside its log-time slot"):
        rec.joint_state(-1.0, JOINTS, np.zeros(3), np.zeros(3), np.zeros(3))
    rec.end("none")
    shard.close()


def _protobuf_tf(ns, frames):
    """The /tf message as protobuf's own objects serialize it (the reference the writer's wire encoder must match)."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    msg = FrameTransforms()
    for name, (p, q) in frames.items():
        tf = msg.transforms.add(parent_frame_id="world", child_frame_id=name)
        tf.timestamp.seconds, tf.timestamp.nanos = divmod(ns, 10**9)
        tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in p)
        tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z = (float(v) for v in q)
    return msg.SerializeToString()


def test_tf_messages_are_protobufs_own_bytes(tmp_path):
    from mcap.reader import make_reader

    rng = np.random.default_rng(5)
    n = 60
    special = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, 1e300])  # proto3 leaves out +0.0 alone
    tracks = {}
    for name in ("toy", "tool_tip", "a_much_longer_frame_name_" * 6):  # a name past 127 bytes: two-byte lengths
        p, q = rng.normal(size=(n, 3)), rng.normal(size=(n, 4))
        for a in (p, q):
            mask = rng.random(a.shape) < 0.25
            a[mask] = rng.choice(special, mask.sum())
        p[:3], q[:3] = 0.0, [1.0, 0.0, 0.0, 0.0]  # an empty translation, a rotation with only w
        tracks[name] = (p, q)
    times = np.r_[0.0, 1.0, 2.0, np.sort(rng.uniform(2, 40, n - 3))]  # whole seconds: nanos 0
    shard = ShardWriter(tmp_path / "s.mcap", "raw")
    rec = shard.begin_episode(123456)  # log times of many seconds: multi-byte varints
    z = np.zeros((n, 1))
    rec.steps(times, ("j",), z, z, z, tracks)
    rec.poses(41.5, {name: (p[5], q[5]) for name, (p, q) in tracks.items()})
    rec.poses(41.75, {"": (np.zeros(3), np.zeros(4))})  # proto3 leaves out an empty frame name too
    rec.end("none")
    shard.close()
    with open(tmp_path / "s.mcap", "rb") as f:
        got = [(m.log_time, m.data) for _, c, m in make_reader(f).iter_messages() if c.topic == "/tf"]
    want = [(int(rec.base_ns + round(t * 1e9)), {k: (p[i], q[i]) for k, (p, q) in tracks.items()}) for i, t in enumerate(times)]
    want.append((int(rec.base_ns + round(41.5e9)), {k: (p[5], q[5]) for k, (p, q) in tracks.items()}))
    want.append((int(rec.base_ns + round(41.75e9)), {"": (np.zeros(3), np.zeros(4))}))
    assert len(got) == n + 2
    for (ns, data), (ns_want, frames) in zip(got, want):
        assert ns == ns_want and data == _protobuf_tf(ns, frames)


def test_raw_images_are_protobufs_own_bytes(tmp_path):
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
    from mcap.reader import make_reader

    rng = np.random.default_rng(6)
    images = [rng.integers(0, 256, shape, dtype=np.uint8) for shape in ((240, 320, 3), (1, 1, 3), (3, 50, 3), (50, 3, 3))]
    images.append(np.zeros((4, 6, 3), np.uint8))  # all-zero pixels are still written
    images.append(images[0][:, ::2])  # not C-contiguous
    images.append(np.zeros((0, 5, 3), np.uint8))  # no pixels: no data field
    shard = ShardWriter(tmp_path / "s.mcap", "raw")
    rec = shard.begin_episode(7)
    times = [0.0, 1.0, 1.25, 33.000000001, 40.5, 41.0, 42.0]  # nanos 0 and not, seconds 0 and many
    for t, rgb in zip(times, images):
        rec.image(t, rgb)
    rec.end("none")
    shard.close()
    with open(tmp_path / "s.mcap", "rb") as f:
        got = [(m.log_time, m.data) for _, c, m in make_reader(f).iter_messages() if c.topic == "/camera/image"]
    assert len(got) == len(images)
    for (ns, data), rgb in zip(got, images):
        h, w, _ = rgb.shape
        pixels = np.ascontiguousarray(rgb).tobytes()
        msg = RawImage(frame_id="camera", width=w, height=h, encoding="rgb8", step=3 * w, data=pixels)
        msg.timestamp.FromNanoseconds(ns)
        assert data == msg.SerializeToString()


@pytest.mark.parametrize("library", ["foxglove_sdk", "mcap"])
def test_steps_write_the_file_the_per_step_calls_write(tmp_path, library):
    """Without a camera the first /tf message comes from the steps: its channel record must land
    where the per-step calls put it (the pure-Python writer writes a record where a channel opens)."""
    rng = np.random.default_rng(8)
    n, names = 4, ("a", "b")
    times = np.arange(n) * 0.02
    joints = [rng.normal(size=(n, 2)) for _ in range(3)]
    poses = {"toy": (rng.normal(size=(n, 3)), rng.normal(size=(n, 4)))}
    images = {0: rng.integers(0, 256, (4, 6, 3), dtype=np.uint8), n - 1: np.zeros((4, 6, 3), np.uint8)}

    def write(name, batch):
        shard = ShardWriter(tmp_path / name, "raw", library=library)
        rec = shard.begin_episode(0)
        if batch:
            rec.steps(times, names, *joints, poses, images)
        else:
            for k, t in enumerate(times):
                rec.joint_state(float(t), names, *(a[k] for a in joints))
                rec.poses(float(t), {f: (p[k], q[k]) for f, (p, q) in poses.items()})
                if k in images:
                    rec.image(float(t), images[k])
        rec.end("none")
        shard.close()
        return (tmp_path / name).read_bytes()

    assert write("batch.mcap", True) == write("steps.mcap", False)
