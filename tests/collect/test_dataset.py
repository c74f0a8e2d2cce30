"""The episode dataset: what the writer wrote, the reader returns equal, one episode at a time."""

from __future__ import annotations

import json

import numpy as np
import pytest

from collect.dataset import CHANNELS, Dataset, DatasetError, ShardWriter, write_index

JOINTS = ("a", "b", "c")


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


def _write(root, image_format, episodes: list[dict], per_shard: int = 2, shuffle: bool = False) -> list[dict]:
    rows = []
    for s in range(0, len(episodes), per_shard):
        shard = ShardWriter(root / f"shard-{s // per_shard:04d}.mcap", image_format)
        for i in range(s, min(s + per_shard, len(episodes))):
            e = episodes[i]
            rec = shard.begin_episode(i, scene="test", individual=i % 2, phase="babbling", skill="random", posture=f"p{i}")
            rec.record("action", 0.0, {"kind": "test", "waypoints": e["target"][:2]})
            for k in range(len(e["images"])):
                t = 0.1 * k
                rec.joint_state(t, JOINTS, e["position"][k], e["velocity"][k], e["target"][k])
                rec.poses(t, {"toy": (e["toy"][k], e["quat"][k]), "hand": (-e["toy"][k], e["quat"][k])})
                rec.image(t, e["images"][k])
            rec.record("outcome", 0.5, {"label": "moved"})
            rec.end("moved", toy_displacement=float(i))
        rows += shard.close()
    write_index(root, list(reversed(rows)) if shuffle else rows)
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
        assert ep.meta["episode_id"] == i and ep.meta["posture"] == f"p{i}" and ep.meta["toy_displacement"] == i
        assert ep.images.dtype == np.uint8
        np.testing.assert_array_equal(ep.images, e["images"])  # bit-exact for PNG and raw
        np.testing.assert_allclose(ep.image_time, 0.1 * np.arange(5), atol=1e-9)
        for key in ("position", "velocity", "target"):
            np.testing.assert_array_equal(ep.joints[key], e[key])
        np.testing.assert_array_equal(ep.poses["toy"].position, e["toy"])
        np.testing.assert_array_equal(ep.poses["toy"].quaternion, e["quat"])
        np.testing.assert_array_equal(ep.poses["hand"].position, -e["toy"])
        assert ep.records["outcome"] == [{"time": 0.5, "label": "moved"}]
        np.testing.assert_array_equal(ep.records["action"][0]["waypoints"], e["target"][:2])
    # Random access returns the same as streaming, and only that episode's messages.
    one = ds.episode(3)
    np.testing.assert_array_equal(one.images, episodes[3]["images"])
    assert len(one.joints["time"]) == 5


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


def test_files_are_final_and_index_sorted(tmp_path):
    rng = np.random.default_rng(2)
    _write(tmp_path, "png", [_episode_data(rng, 2) for _ in range(3)], shuffle=True)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["index.parquet", "shard-0000.mcap", "shard-0001.mcap"]  # no *.tmp left behind
    ds = Dataset(tmp_path)
    assert [r["episode_id"] for r in ds.rows] == [0, 1, 2]
    assert list(ds.index.column_names[:4]) == ["episode_id", "file", "start_ns", "end_ns"]
    spans = [(r["start_ns"], r["end_ns"]) for r in ds.rows]
    assert all(a[1] < b[0] for a, b in zip(spans, spans[1:]))  # disjoint log-time spans


def test_plain_mcap_reader_decodes_with_protobuf(tmp_path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    rng = np.random.default_rng(3)
    _write(tmp_path, "png", [_episode_data(rng, 3)])
    with open(tmp_path / "shard-0000.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        seen = {}
        for _, channel, _message, decoded in reader.iter_decoded_messages(topics=["/camera/image", "/tf"]):
            seen.setdefault(channel.topic, []).append(decoded)
        summary = reader.get_summary()
    assert seen["/camera/image"][0].format == "png" and len(seen["/camera/image"]) == 3
    first = seen["/tf"][0].transforms
    assert [f.child_frame_id for f in first] == ["toy", "hand"] and first[0].parent_frame_id == "world"
    schemas = {s.name: s.encoding for s in summary.schemas.values()}
    assert schemas["foxglove.CompressedImage"] == "protobuf"
    assert schemas["mindseye.JointState"] == "jsonschema"
    assert (
        json.loads(next(s.data for s in summary.schemas.values() if s.name == "mindseye.JointState"))["title"]
        == CHANNELS["joint_states"].schema_name
    )
    assert all(c.message_encoding in ("protobuf", "json") for c in summary.channels.values())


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
    damaged[200:260] = b"\x00" * 60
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
    (tmp_path / "index.parquet").write_bytes(b"PAR1garbage")
    with pytest.raises(DatasetError, match=r"index\.parquet: unreadable Parquet index"):
        Dataset(tmp_path)


def test_an_unfinished_episode_is_kept_as_failed(tmp_path):
    shard = ShardWriter(tmp_path / "shard-0000.mcap")
    rec = shard.begin_episode(0, scene="test", individual=0, phase="babbling", skill="random")
    rec.joint_state(0.0, JOINTS, np.zeros(3), np.zeros(3), np.ones(3))
    rows = shard.close()  # e.g. an exception escaped the rollout
    write_index(tmp_path, rows)
    ep = Dataset(tmp_path).episode(0)
    assert ep.meta["failed"] and ep.meta["outcome"] == "failed" and ep.meta["error"] == "episode not ended"
    np.testing.assert_array_equal(ep.joints["target"], [[1, 1, 1]])


def test_times_outside_the_episode_slot_are_refused(tmp_path):
    shard = ShardWriter(tmp_path / "s.mcap")
    rec = shard.begin_episode(0, scene="test", individual=0, phase="x", skill="y")
    with pytest.raises(ValueError, match="outside its log-time slot"):
        rec.joint_state(-1.0, JOINTS, np.zeros(3), np.zeros(3), np.zeros(3))
    rec.end("none")
    shard.close()
