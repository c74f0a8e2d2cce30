"""The evaluate run's Rerun recording: a tiny .rrd written, verified by `rerun rrd verify`, and read back by Rerun's reader."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
import pytest
import rerun as rr
from support import blueprint_containers, blueprint_views, query_matches

from mindseye.evaluate.mind import Trace
from mindseye.evaluate.recording import (
    RecordedTest,
    Recording,
    choice_text,
    entity_part,
    map_bounds,
    map_image,
    outline,
    q_focus,
)
from mindseye.evaluate.report import _record as write_recording
from mindseye.perception.camera import CameraModel, quat_to_matrix

EXP, INDIVIDUAL, TEST = "exp1", "infant 03", "tool_far_from_toy"
TEST_PATH = "/exp1/infant_03/tool_far_from_toy"  # "infant 03" sanitised
LABELS = [f"skill_{k}" for k in range(10)]
SUMMARY = "## Experiment 1\n\n- success 75 %"

# Rerun reports an archetype it cannot build as a warning and logs it empty: here that fails the test.
pytestmark = pytest.mark.filterwarnings("error")


@pytest.fixture(scope="module", autouse=True)
def strict_rerun():
    previous = rr.strict_mode()
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(previous)


def _camera() -> CameraModel:
    # Looking down and forward at a table from above its edge; a generic rotation so that a swapped
    # axis or a transposed matrix shows in the projection.
    rotation = quat_to_matrix(np.array([0.9, 0.35, -0.1, 0.2]))
    return CameraModel(32, 24, 50.0, np.array([0.1, -0.4, 0.9]), rotation)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A recording of one test, two steps: what was logged, and the file."""
    rng = np.random.default_rng(0)
    data = {
        "camera": _camera(),
        "images": rng.integers(0, 256, size=(2, 24, 32, 3), dtype=np.uint8),
        "maps": rng.random((3, 2, 6, 8)),  # the maps at steps 0 and 1, and the one after step 1
        "imagined": rng.random((2, 2, 6, 8)),
        "pmc": rng.random((2, 10)),
        "chosen": [3, 7],
        "q": rng.random((10, 2 * 6 * 8 + 3)),  # the map's inputs, then 3 units
    }
    folder = tmp_path_factory.mktemp("rrd")
    figure = folder / "fig7.png"
    data["figure"] = rng.integers(0, 256, size=(12, 20, 3), dtype=np.uint8)
    cv2.imwrite(str(figure), data["figure"])
    data["q_values"] = rng.random((2, 10))
    path = folder / "results" / "run1.rrd"
    focus = {(EXP, INDIVIDUAL): (7, 1)}  # where the Q tensor's view opens
    view = RecordedTest(
        INDIVIDUAL, TEST, "18 months (4 events, 4 skills)", "tool far · planning · infant 3", (1.0, 7.0, 0.0, 5.0)
    )
    with Recording(path, "run1", [EXP], {EXP: [view]}, {EXP: ["fig7"]}, focus) as rec:
        rec.camera(EXP, data["camera"])
        rec.overview(EXP, SUMMARY, {"fig7": figure})
        rec.q_weights(EXP, INDIVIDUAL, data["q"], LABELS, (2, 6, 8))
        for step in range(2):
            image, pc_map, imagined, pmc = (data[k][step] for k in ("images", "maps", "imagined", "pmc"))
            rec.test_step(
                EXP, INDIVIDUAL, TEST, step, 2.5 * step, image, pc_map, imagined, pmc, data["chosen"][step], LABELS,
                data["q_values"][step], 0.25 * (step + 1),
            )  # fmt: skip
            rec.real_next(EXP, INDIVIDUAL, TEST, step, 2.5 * step + 1.0, data["maps"][step + 1], float(step))
        # Our own stream: nothing was made the global or the thread's default recording.
        assert rr.get_global_data_recording() is None and rr.get_thread_local_data_recording() is None
    return data, path


def _rows(path: Path, store=None) -> dict[str, list[dict]]:
    """Every entity's rows (column name -> Python value) from Rerun's own reader, in logging order."""
    rows = defaultdict(list)
    for chunk in rr.chunk.RrdReader(path).stream(store=store):
        rows[chunk.entity_path] += chunk.to_record_batch().to_pylist()
    return {entity: sorted(r, key=lambda row: row["rerun.controls.RowId"]) for entity, r in rows.items()}


def _column(rows: list[dict], component: str, index: str | None = None) -> dict:
    """One component's values, keyed by the index (None for static rows), the last row winning."""
    return {row.get(index) if index else None: row[component] for row in rows if row.get(component) is not None}


def _rerun() -> str:
    beside = Path(sys.executable).parent / "rerun"
    found = str(beside) if beside.exists() else shutil.which("rerun")
    assert found, "the rerun command line (rerun-sdk) is not installed"
    return found


def test_the_file_verifies(written):
    _, path = written
    result = subprocess.run([_rerun(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr


def test_one_recording_of_the_run(written):
    _, path = written
    reader = rr.chunk.RrdReader(path)
    (recording,) = reader.recordings()
    assert recording.application_id == "mindseye"
    assert _column(_rows(path)["/__properties"], "RecordingInfo:name") == {None: ["run1"]}


def test_camera_images_round_trip_under_the_tests_pinhole(written):
    data, path = written
    rows = _rows(path)
    images = _column(rows[f"{TEST_PATH}/camera/image"], "EncodedImage:blob", "test_step")
    media = _column(rows[f"{TEST_PATH}/camera/image"], "EncodedImage:media_type", "test_step")
    assert sorted(images) == [0, 1]
    for step in (0, 1):
        assert media[step] == ["image/png"]  # lossless: the frame's pixels as they were
        (blob,) = images[step]
        decoded = cv2.imdecode(np.array(blob, dtype=np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
        np.testing.assert_array_equal(decoded, data["images"][step])
    assert "Pinhole:image_from_camera" in rows[f"{TEST_PATH}/camera"][0]  # the parent of the image is a pinhole


def _pinhole_projection(rows: list[dict], points: np.ndarray) -> np.ndarray:
    """Pixel coordinates of world points through a logged Transform3D + Pinhole, as Rerun composes them."""
    (row,) = rows
    (translation,), (flat_r,), (flat_k,), (xyz,) = (
        row[c] for c in ("Transform3D:translation", "Transform3D:mat3x3", "Pinhole:image_from_camera", "Pinhole:camera_xyz")
    )
    r = np.reshape(flat_r, (3, 3), order="F")  # Rerun stores matrices column-major
    k = np.reshape(flat_k, (3, 3), order="F")
    assert xyz == [3, 1, 6]  # RUB: x right, y up, z back (rerun.components.ViewCoordinates' codes)
    camera = (points - np.asarray(translation)) @ r  # world -> camera (RUB): r.T @ (p - t)
    rdf = camera * np.array([1.0, -1.0, -1.0])  # RUB -> RDF, the frame image_from_camera projects in
    uvw = rdf @ k.T
    return uvw[:, :2] / uvw[:, 2:]


@pytest.mark.parametrize("entity", ["/exp1/camera", f"{TEST_PATH}/camera"])
def test_the_pinhole_projects_as_the_camera_model(written, entity):
    data, path = written
    camera = data["camera"]
    # Points in front of the camera (along its -z), off its axis in both directions.
    offsets = np.array([[0.0, 0.0, -0.8], [0.1, 0.05, -0.6], [-0.2, 0.1, -1.2], [0.05, -0.15, -0.5]])
    points = camera.position + offsets @ camera.rotation.T
    expected = camera.project(points)
    assert np.all((expected > 0) & (expected < [camera.width, camera.height]))  # inside the image
    np.testing.assert_allclose(_pinhole_projection(_rows(path)[entity], points), expected, atol=1e-3)


def test_pc_maps_are_logged_as_coloured_channels(written):
    data, path = written
    rows = _rows(path)

    def image(entity: str, step: int) -> np.ndarray:
        (buffer,) = _column(rows[f"{TEST_PATH}/{entity}"], "Image:buffer", "test_step")[step]
        return np.array(buffer, dtype=np.uint8).reshape(6, 8, 3)

    for step in (0, 1):
        for entity, m in [
            ("pc_map", data["maps"][step]),
            ("imagined", data["imagined"][step]),
            ("real_next", data["maps"][step + 1]),
        ]:
            rgb = image(entity, step)
            np.testing.assert_array_equal(rgb[..., 1], np.round(m[0] * 255))  # the tool, green
            np.testing.assert_array_equal(rgb[..., 0], np.round(m[1] * 255))  # the toy, red
            assert not rgb[..., 2].any()


def test_pmc_bar_charts_and_the_choice_round_trip(written):
    data, path = written
    rows = _rows(path)
    charts = _column(rows[f"{TEST_PATH}/pmc"], "BarChart:values", "test_step")
    choices = _column(rows[f"{TEST_PATH}/choice"], "TextDocument:text", "test_step")  # the last at each step
    for step in (0, 1):
        (chart,) = charts[step]
        assert chart["shape"] == [10]
        np.testing.assert_array_equal(chart["buffer"], data["pmc"][step])
        chosen, pmc, q = data["chosen"][step], data["pmc"][step], data["q_values"][step]
        (text,) = choices[step]
        assert text == choice_text(step, LABELS, pmc, chosen, q, 0.25 * (step + 1), float(step))
        assert f"### step {step}: {LABELS[chosen]}" in text
        assert f"PMC activation {pmc[chosen]:.3f} = affordance {pmc[chosen] - q[chosen]:.3f} + Q {q[chosen]:.3f}" in text
        assert f"imagined: the goal with probability {0.25 * (step + 1):.2f}" in text
        assert ("real: the goal reached (reward 1)" if step else "real: no goal (reward 0)") in text
    sim_times = {row["test_step"]: row["sim_time"].total_seconds() for row in rows[f"{TEST_PATH}/pmc"]}
    assert sim_times == {0: 0.0, 1: 2.5}


def test_the_choice_text_names_every_neuron_with_its_bar_and_marks_the_chosen():
    pmc, q = np.array([0.5, 2.0, -1.0]), np.array([0.25, 1.5, 0.0])
    text = choice_text(0, ["0:pull", "1:push", "2:-"], pmc, 1, q)
    rows = [line for line in text.splitlines() if line.startswith("| ") and "neuron" not in line and "---" not in line]
    assert rows == [
        "|  | 0:pull | 0.500 | 0.250 | " + "\u2588" * 2 + " |",  # 10 blocks for the largest activation, 2.5 -> 2
        "| \u25b6 | 1:push | 2.000 | 1.500 | " + "\u2588" * 10 + " |",
        "|  | 2:- | -1.000 | 0.000 |  |",  # a negative activation has no bar
    ]
    assert "imagined" not in text and "real" not in text  # neither was given
    assert "PMC activation 2.000 = affordance 0.500 + Q 1.500" in text


def test_outlines_run_along_the_full_cells_in_the_frames_pixels():
    plane = np.zeros((3, 4))
    plane[1, 1] = 0.3  # one cell, above the level
    plane[1, 2] = 0.2  # below it
    segments = outline(plane, 40, 30)  # a cell is 10 x 10 pixels
    assert sorted(map(tuple, segments.reshape(-1, 4).tolist())) == sorted(
        [(10, 10, 20, 10), (10, 20, 20, 20), (10, 10, 10, 20), (20, 10, 20, 20)]
    )
    plane[1, 2] = 1.0  # two cells side by side: their shared edge is not drawn
    segments = outline(plane, 40, 30).reshape(-1, 4).tolist()
    assert len(segments) == 6 and [20, 10, 20, 20] not in segments
    assert outline(np.zeros((3, 4)), 40, 30).shape == (0, 2, 2)
    edge = np.zeros((3, 4))
    edge[0, 0] = 1.0  # at the map's corner: its border edges are drawn too
    assert len(outline(edge, 40, 30)) == 4


def test_map_bounds_frame_the_objects_with_a_margin_within_the_map():
    m = np.zeros((1, 24, 32))
    m[0, 10, 20] = 1.0
    assert map_bounds([m]) == (17.0, 25.0, 7.0, 14.0)  # 3 cells each side; 17-24 is 7 wide < 8, widened to a quarter
    m2 = np.zeros((1, 24, 32))
    m2[0, 0, 31] = 0.5  # at the corner: shifted back inside the map
    x0, x1, y0, y1 = map_bounds([m, m2])
    assert (x0, x1) == (14.0, 32.0) and (y0, y1) == (0.0, 17.0)  # 17-35 and -3-14, each shifted by 3
    assert map_bounds([np.zeros((2, 6, 8))]) is None and map_bounds([]) is None


def test_q_weights_and_neuron_names_are_static(written):
    data, path = written
    rows = _rows(path)
    ((tensor,),) = _column(rows["/exp1/infant_03/q"], "Tensor:data").values()
    assert (tensor["shape"], tensor["names"]) == ([10, 2, 6, 8], ["neuron", "channel", "height", "width"])
    # neuron k's weights on channel c are the map of c as the Q input lays it out (C, H, W flattened)
    np.testing.assert_array_equal(np.reshape(tensor["buffer"], (10, 2, 6, 8)).reshape(10, -1), data["q"][:, :96])
    assert all("test_step" not in row for row in rows["/exp1/infant_03/q"])
    ((names,),) = _column(rows["/exp1/infant_03/neurons"], "TextDocument:text").values()
    units = " | ".join(f"{v:.3f}" for v in data["q"][7, 96:])
    assert f"| 7 | skill_7 | {units} |" in names.splitlines()
    assert names.splitlines()[0] == "| neuron | name | Q input 96 | Q input 97 | Q input 98 |"  # after the 96 map inputs


def _slice_selections(path: Path) -> list[list[dict]]:
    """The tensor views' slice selections (dimension, index) of the recording's one blueprint."""
    (store,) = rr.chunk.RrdReader(path).blueprints()
    return [
        row["TensorSliceSelection:indices"]
        for chunk in rr.chunk.RrdReader(path).stream(store=store)
        for row in chunk.to_record_batch().to_pylist()
        if row.get("TensorSliceSelection:indices") is not None
    ]


def test_the_q_view_opens_on_the_neuron_and_channel_given(written):
    _, path = written
    selected = _slice_selections(path)
    assert selected == [[{"dimension": 0, "index": 7}, {"dimension": 1, "index": 1}]]


def test_the_evaluate_stage_opens_each_q_view_on_the_largest_weights_of_the_q_it_logs(tmp_path):
    rng = np.random.default_rng(1)
    step = {"step": 0, "sim_time": 0.0, "image": rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)}
    step |= {"pc_map": rng.random((2, 6, 8)), "imagined": rng.random((2, 6, 8)), "real_next": rng.random((2, 6, 8))}
    step |= {"pmc": rng.random(10), "chosen": 3}
    first, second = np.zeros((10, 96)), np.zeros((10, 96))
    first[4, 48 + 7] = 1.0  # neuron 4, channel 1: the Q of the individual's first traced test, the one logged
    second[2, 5] = 9.0  # a later test's Q (another strategy's) is not what the view shows
    traces = [Trace("tool_use", "infant-007", test, LABELS, q, [step]) for test, q in (("a", first), ("b", second))]
    path = tmp_path / "run.rrd"
    write_recording(path, "run", traces, {"icub_tool": _camera()}, [], [])
    selected = _slice_selections(path)
    assert selected == [[{"dimension": 0, "index": 4}, {"dimension": 1, "index": 1}]]  # one view per individual


def test_q_focus_is_the_neuron_and_channel_with_the_largest_map_weights():
    w = np.zeros((4, 2 * 3 * 5 + 2))
    assert q_focus(w, (2, 3, 5)) == (0, 0)  # nothing trained: the first
    w[1, :15] = 0.5  # neuron 1, channel 0: norm 0.5 * sqrt(15) = 1.94
    w[2, 15 + 4] = -1.5  # neuron 2, channel 1: one large negative weight, norm 1.5
    w[3, 30:] = 9.0  # the units after the map do not count
    assert q_focus(w, (2, 3, 5)) == (1, 0)
    w[2, 15 + 5] = 1.5  # norm 1.5 * sqrt(2) = 2.12
    assert q_focus(w, (2, 3, 5)) == (2, 1)


def test_q_weights_must_begin_with_the_map(tmp_path):
    with Recording(tmp_path / "q.rrd", "run", [EXP]) as rec:
        with pytest.raises(ValueError, match=re.escape("Q weights of 5 inputs cannot begin with a 2x6x8 map (96 inputs)")):
            rec.q_weights(EXP, INDIVIDUAL, np.zeros((10, 5)), LABELS, (2, 6, 8))


def test_one_blueprint_lays_out_the_overview_and_the_test_and_its_views_show_what_was_logged(written):
    _, path = written
    (store,) = rr.chunk.RrdReader(path).blueprints()  # one blueprint: the viewer opens on it
    views = blueprint_views(path, store)
    t = TEST_PATH.lstrip("/")  # blueprints store view origins without the leading slash
    assert {(kind, origin) for kind, origin, _ in views} == {
        ("TextDocument", "exp1/overview/summary"),
        ("2D", "exp1/overview/fig7"),
        ("2D", f"{t}/camera"),
        ("2D", f"{t}/maps"),
        ("TextDocument", f"{t}/choice"),
        ("Tensor", "exp1/infant_03/q"),
        ("TextDocument", "exp1/infant_03/neurons"),
    }
    rows = _rows(path)
    images = [e for e, r in rows.items() if any(row.get("Image:buffer") or row.get("EncodedImage:blob") for row in r)]
    for kind, origin, queries in views:
        shown = [e for e in rows if any(query_matches(q, e) for q in queries)]
        assert shown, f"the {kind} view at {origin} shows no logged entity"
        if kind == "2D":  # every image view has an image under it
            assert any(e in images for e in shown), f"the 2D view at {origin} has no image"
    # the tabs: the experiment, its overview first, the test's group, the test named by what it compares
    names = {c.get("display_name", [None])[0] for c in blueprint_containers(path, store)}
    assert {"exp1", "overview", "18 months (4 events, 4 skills)", "tool far · planning · infant 3"} <= names
    assert "infant_03: Q weights" in names  # the individual's Q, a tab of its group
    printed = subprocess.run([_rerun(), "rrd", "print", str(path)], capture_output=True, text=True, timeout=60)
    assert printed.returncode == 0, printed.stderr
    activated = re.findall(
        r'BlueprintActivationCommand\(StoreId\(Blueprint, "mindseye", "([^"]+)"\), make_active: true', printed.stdout
    )
    assert activated == [store.recording_id]


def test_the_overview_is_static_its_figure_the_png_as_written(written):
    data, path = written
    rows = _rows(path)
    for entity in ("/exp1/overview/summary", "/exp1/overview/fig7"):
        assert rows[entity] and all("test_step" not in r and "sim_time" not in r for r in rows[entity])  # static
    assert _column(rows["/exp1/overview/summary"], "TextDocument:text") == {None: [SUMMARY]}
    ((blob,),) = _column(rows["/exp1/overview/fig7"], "EncodedImage:blob").values()
    np.testing.assert_array_equal(cv2.imdecode(np.array(blob, dtype=np.uint8), cv2.IMREAD_COLOR), data["figure"])


def test_the_three_maps_are_one_image_cropped_to_the_tests_bounds(written):
    data, path = written
    rows = _rows(path)
    strips = _column(rows[f"{TEST_PATH}/maps"], "Image:buffer", "test_step")
    formats = _column(rows[f"{TEST_PATH}/maps"], "Image:format", "test_step")
    for step in (0, 1):
        ((fmt,),) = [formats[step]]
        (buffer,) = strips[step]
        got = np.array(buffer, np.uint8).reshape(fmt["height"], fmt["width"], 3)
        # bounds (1, 7, 0, 5): columns 1-6 and rows 0-4 of each 6x8 map, then a grey column between
        maps = (data["maps"][step], data["imagined"][step], data["maps"][step + 1])
        expected = [map_image(m)[0:5, 1:7] for m in maps]
        np.testing.assert_array_equal(got[:, 0:6], expected[0])
        np.testing.assert_array_equal(got[:, 7:13], expected[1])
        np.testing.assert_array_equal(got[:, 14:20], expected[2])
        assert (got[:, [6, 13]] == 96).all() and got.shape == (5, 20, 3)


def test_the_objects_are_outlined_over_the_camera_frame(written):
    data, path = written
    rows = _rows(path)
    camera = data["camera"]
    for entity, maps in (("imagined", data["imagined"]), ("real", data["maps"][1:])):
        strips = _column(rows[f"{TEST_PATH}/camera/{entity}"], "LineStrips2D:strips", "test_step")
        for step in (0, 1):
            expected = np.concatenate([outline(p, camera.width, camera.height) for p in maps[step]])
            np.testing.assert_allclose(np.array(strips[step], float), expected)


def test_map_image_greys_a_single_channel_and_refuses_other_shapes():
    m = np.array([[[0.0, 0.5, 1.0, 2.0]]])  # (1, 1, 4); 2.0 is clipped
    np.testing.assert_array_equal(map_image(m), [[0, 128, 255, 255]])
    with pytest.raises(ValueError, match=re.escape("a PC map has shape (C, h, w) with C = 1 or 2, got (3, 1, 4)")):
        map_image(np.zeros((3, 1, 4)))


@pytest.mark.parametrize(
    ("name", "part"), [("infant_03", "infant_03"), ("infant 03", "infant_03"), ("a/b!", "a_b_"), ("v1.2-x", "v1.2-x")]
)
def test_entity_part_keeps_only_safe_characters(name, part):
    assert entity_part(name) == part


@pytest.mark.parametrize("name", ["", "..", "__properties"])
def test_entity_part_refuses_empty_dotted_and_reserved_names(name):
    with pytest.raises(ValueError, match=re.escape(f"{name!r} cannot name an entity path part")):
        entity_part(name)


def test_misuse_is_refused(tmp_path):
    rng = np.random.default_rng(1)
    image, pc, pmc = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8), rng.random((2, 6, 8)), rng.random(10)
    with Recording(tmp_path / "r.rrd", "run", [EXP]) as rec:
        with pytest.raises(ValueError, match=re.escape("experiment 'exp2' is not one of this recording's: exp1")):
            rec.overview("exp2", "text")
        with pytest.raises(ValueError, match=re.escape("Recording.camera('exp1', ...) must come before the experiment's first")):
            rec.test_step(EXP, "a", TEST, 0, None, image, pc, None, pmc, 0, LABELS)
        rec.camera(EXP, _camera())
        with pytest.raises(ValueError, match=re.escape("the camera image is 16x24, the camera 32x24")):
            rec.test_step(EXP, "a", TEST, 0, None, image[:, :16], pc, None, pmc, 0, LABELS)
        rec.test_step(EXP, "a b", TEST, 0, None, image, pc, None, pmc, 0, LABELS)
        with pytest.raises(ValueError, match=re.escape("'a_b' and 'a b' both become the entity path part 'a_b'")):
            rec.test_step(EXP, "a_b", TEST, 0, None, image, pc, None, pmc, 0, LABELS)
        with pytest.raises(ValueError, match=re.escape("exp1/a_b: the PMC neurons were")):
            rec.test_step(EXP, "a b", TEST, 1, None, image, pc, None, pmc, 0, LABELS[::-1])
        with pytest.raises(ValueError, match=re.escape("chosen neuron 10 is not one of the 10 PMC neurons")):
            rec.test_step(EXP, "a b", TEST, 1, None, image, pc, None, pmc, 10, LABELS)
        with pytest.raises(ValueError, match=re.escape("q_values has shape (3,), pmc (10,)")):
            rec.test_step(EXP, "a b", TEST, 1, None, image, pc, None, pmc, 0, LABELS, np.zeros(3))
        with pytest.raises(ValueError, match=re.escape("an individual cannot be named 'camera'")):
            rec.real_next(EXP, "camera", TEST, 0, None, pc)
        with pytest.raises(ValueError, match=re.escape("an individual cannot be named 'overview'")):
            rec.real_next(EXP, "overview", TEST, 0, None, pc)
    with pytest.raises(ValueError, match=re.escape(f"the recording {tmp_path / 'r.rrd'} is closed")):
        rec.overview(EXP, "text")
    with Recording(tmp_path / "s.rrd", "run", [EXP], {EXP: [("a", TEST)]}) as rec:  # the layout sent at once
        with pytest.raises(ValueError, match=re.escape("exp1: the test b/tool_far_from_toy was not given to the recording")):
            rec.real_next(EXP, "b", TEST, 0, None, pc)
        with pytest.raises(ValueError, match=re.escape("exp1: the figure 'fig' was not declared in overviews")):
            rec.overview(EXP, "text", {"fig": tmp_path / "fig.png"})
