"""The dataset format, declared once: layout, channels, index columns, side tables, version.

A dataset is one folder (LeRobot's habit of keeping the layout as path templates)::

    data/<scene>/
        info.json                 format version, scene, channels, columns (written first)
        config.yaml               the resolved pipeline configuration that produced it
        infant-000-0000.mcap      episodes of producer 0 (an infant; robot-NNN-* in fetch_sort),
        infant-000-0001.mcap      zstd chunks; written as *.mcap.tmp and renamed when complete
        ...
        skills.parquet            side table (icub_tool): one row per discovered skill
        index.parquet             one row per episode (written last, atomically)

Every episode owns a disjoint log-time span in its shard (:data:`EPISODE_SLOT_NS`), opened and closed
by a message on ``/episode``; ``index.parquet`` holds each episode's file and span, so a reader seeks to
one episode through the MCAP chunk index and streams it alone. Both the writer
(:mod:`mindseye.dataset.writer`) and the reader (:mod:`mindseye.dataset.reader`) use :data:`CHANNELS`,
:func:`index_schema` and :data:`SIDE_TABLES`; a dataset of another :data:`FORMAT_VERSION` is refused.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import pyarrow as pa

from mindseye.vocab import ACTIONS, BELIEFS, COLORS, EVENTS, LABELS, OUTCOMES, SCENES

__all__ = [
    "CHANNELS",
    "CONFIG_PATH",
    "EPISODE_SLOT_NS",
    "FORMAT_VERSION",
    "GENERIC",
    "INDEX_COLUMNS",
    "INDEX_PATH",
    "INFO_PATH",
    "PRODUCERS",
    "ROWS_SUFFIX",
    "SCENE_CHANNELS",
    "SIDE_TABLES",
    "WORLD_FRAME",
    "CAMERA_FRAME",
    "Channel",
    "Column",
    "index_schema",
    "shard_name",
    "side_schema",
]

# Raised whenever a reader of the previous version would misread a dataset (4: the iCub's episodes
# go on until the toy is at rest, and their outcomes are judged then).
FORMAT_VERSION = 4

INFO_PATH = "info.json"
CONFIG_PATH = "config.yaml"
INDEX_PATH = "index.parquet"
SHARD_TEMPLATE = "{producer}-{individual:03d}-{shard:04d}.mcap"
ROWS_SUFFIX = ".rows.parquet"  # per-producer index rows, gathered into index.parquet at the end
PRODUCERS: dict[str, str] = {"icub_tool": "infant", "fetch_sort": "robot", "generic": "source"}  # kind -> file prefix
GENERIC = "generic"  # the kind of a dataset brought from elsewhere (mindseye.dataset.generic), not collected here

EPISODE_SLOT_NS = 10**11  # each episode id owns 100 s of log time: episode k starts at (k + 1) slots
WORLD_FRAME = "world"
CAMERA_FRAME = "camera"  # the robot camera's optical frame (x right, y down, z forward)


def shard_name(producer: str, individual: int, shard: int) -> str:
    return SHARD_TEMPLATE.format(producer=producer, individual=individual, shard=shard)


# --- channels ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Channel:
    """One channel kind: its topic, its schema and, for JSON, the JSON Schema of every message."""

    topic: str
    schema_name: str
    encoding: Literal["protobuf", "json"]
    json_schema: Mapping[str, Any] | None = None
    doc: str = ""


def _object(title: str, properties: dict[str, Any], required: list[str], **extra: Any) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": False,
        **extra,
    }


def _numbers(n: int | None = None, description: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"type": "array", "items": {"type": "number"}}
    if n is not None:
        out |= {"minItems": n, "maxItems": n}
    return out | ({"description": description} if description else {})


_DMP_ACTION = {
    "type": "object",
    "properties": {
        "kind": {"const": "dmp"},
        "theta": _numbers(description="7 goals then 7 x 4 shape weights (rad)"),
        "y0": _numbers(description="start joint positions (rad)"),
        "duration": {"type": "number", "description": "tau (s)"},
    },
    "required": ["kind", "theta", "y0", "duration"],
    "additionalProperties": False,
}
_IK_ACTION = {
    "type": "object",
    "properties": {
        "kind": {"const": "ik"},
        "action": {"enum": list(ACTIONS), "description": "Table 1"},
        "target": _numbers(3, "gripper-point target in the robot frame (m)"),
        "reached": {"type": "boolean"},
        "position_error": {"type": "number", "description": "m"},
        "q": _numbers(7, "the arm joints solved for the target (rad)"),
        "belief_before": {"enum": list(BELIEFS)},
        "belief_after": {"enum": list(BELIEFS)},
    },
    "required": ["kind", "action", "target", "reached", "position_error", "q", "belief_before", "belief_after"],
    "additionalProperties": False,
}
_ICUB_OUTCOME = {
    "type": "object",
    "properties": {
        "label": {"enum": list(LABELS), "description": "the event the HIP units detected"},
        "true_event": {"enum": list(LABELS), "description": "the same classifier on the physics"},
        "reward": {"type": "number", "description": "PI^BB progress toward the target event (0 without one)"},
        "toy_displacement": _numbers(3, "m, physics"),
        "min_tool_toy_distance": {"type": "number", "description": "m, physics"},
        "contact": {"type": "boolean", "description": "physics: tool within contact_distance of the toy"},
    },
    "required": ["label", "true_event", "reward", "toy_displacement", "min_tool_toy_distance", "contact"],
    "additionalProperties": False,
}
_FETCH_OUTCOME = {
    "type": "object",
    "properties": {
        "label": {"enum": list(OUTCOMES)},
        "object_displacement": _numbers(3, "m, physics"),
        "goal": {"enum": ["", "left", "right"], "description": "the users' goal for the object's colour"},
        "goal_reached": {"type": "boolean"},
    },
    "required": ["label", "object_displacement", "goal", "goal_reached"],
    "additionalProperties": False,
}

CHANNELS: dict[str, Channel] = {
    "episode": Channel(
        "/episode",
        "mindseye.Episode",
        "json",
        _object(
            "mindseye.Episode",
            {"episode_id": {"type": "integer", "minimum": 0}, "marker": {"enum": ["begin", "end"]}},
            ["episode_id", "marker"],
        ),
        "begin / end marker with the episode id",
    ),
    "image_png": Channel("/camera/image", "foxglove.CompressedImage", "protobuf", doc="the robot camera, PNG (lossless)"),
    "image_raw": Channel("/camera/image", "foxglove.RawImage", "protobuf", doc="the robot camera, rgb8"),
    "calibration": Channel(
        "/camera/calibration",
        "foxglove.CameraCalibration",
        "protobuf",
        doc="the camera's intrinsics, frame_id camera, at the start of every episode",
    ),
    "tf": Channel(
        "/tf",
        "foxglove.FrameTransforms",
        "protobuf",
        doc="world -> tracked frames every control step; world -> camera (static) at the start",
    ),
    "joint_states": Channel(
        "/joint_states",
        "mindseye.JointState",
        "json",
        _object(
            "mindseye.JointState",
            {
                "name": {"type": "array", "items": {"type": "string"}},
                "position": _numbers(description="rad"),
                "velocity": _numbers(description="rad/s"),
                "target": _numbers(description="rad: the position target being executed"),
            },
            ["name", "position", "velocity", "target"],
        ),
        "arm joint positions, velocities, targets",
    ),
    "action": Channel(
        "/action",
        "mindseye.Action",
        "json",
        {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "mindseye.Action",
            "description": "the command being executed: a DMP (icub_tool) or an IK action (fetch_sort)",
            "oneOf": [_DMP_ACTION, _IK_ACTION],
        },
        "DMP parameters (iCub), or the action, its IK target and result, the beliefs (Fetch)",
    ),
    "outcome": Channel(
        "/outcome",
        "mindseye.Outcome",
        "json",
        {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "mindseye.Outcome",
            "description": "the judgement of the episode's evidence (recomputable, see mindseye.events)",
            "oneOf": [_ICUB_OUTCOME, _FETCH_OUTCOME],
        },
        "the detected and the true event, reward, displacement (iCub); the outcome and goal (Fetch)",
    ),
    "mask": Channel(
        "/camera/mask",
        "foxglove.CompressedImage",
        "protobuf",
        doc="generic datasets: a map channel's mask for the camera frame of the same time, PNG (0 or 255), frame_id the channel",
    ),
    "evidence": Channel(
        "/evidence",
        "mindseye.Evidence",
        "json",
        _object(
            "mindseye.Evidence",
            {
                "step_time": _numbers(description="s: the control steps, as on /tf and /joint_states"),
                "tool_toy_distance": _numbers(description="m per control step, physics (negative: penetration)"),
                "settle_time": {"type": "number", "minimum": 0, "description": "s held after the movement for the toy to rest"},
            },
            ["step_time", "tool_toy_distance", "settle_time"],
        ),
        "what the simulator measured that no other channel carries (iCub: tool-toy distance per step, settle time)",
    ),
}


# The channels each scene's datasets hold (the image channel is image_png or image_raw, per dataset).
SCENE_CHANNELS: dict[str, tuple[str, ...]] = {
    "icub_tool": ("episode", "calibration", "tf", "joint_states", "action", "evidence", "outcome"),
    "fetch_sort": ("episode", "calibration", "tf", "joint_states", "action", "outcome"),
    GENERIC: ("episode",),  # and "mask" when the dataset brings masks
}


# --- index columns ------------------------------------------------------------------------------
class Column(NamedTuple):
    name: str
    type: pa.DataType
    doc: str


_F, _I, _S, _B = pa.float64(), pa.int64(), pa.string(), pa.bool_()

COMMON_COLUMNS: tuple[Column, ...] = (
    Column("episode_id", _I, "unique in the dataset; producer i's ids start at i * 100000"),
    Column("file", _S, "the MCAP shard holding the episode"),
    Column("start_ns", _I, "log time of its begin marker"),
    Column("end_ns", _I, "log time of its end marker"),
    Column("scene", _S, f"one of {', '.join(SCENES)} (collected here) or {GENERIC}"),
    Column("individual", _I, "the infant or robot"),
    Column("phase", _S, "babbling, pibb, experience (iCub); exhaustive, random (Fetch)"),
    Column("skill", _S, "the controller: dmp or ik"),
    Column("outcome", _S, "the episode's label (detected event, Fetch outcome, or failed)"),
    Column("failed", _B, "the rollout raised (e.g. the physics diverged); its messages are kept"),
    Column("error", _S, "why it failed"),
    Column("n_images", _I, "frames on /camera/image"),
    Column("n_joint_states", _I, "messages on /joint_states"),
)

ICUB_COLUMNS: tuple[Column, ...] = (
    Column("infant_events", _S, f"comma-separated events the infant detects (of {', '.join(EVENTS)})"),
    Column("posture", _S, "initial posture, or after:<episode id> for a second skill"),
    Column("babbling", _I, "babbling rollout number (pibb: the babbling rollout the refinement started from)"),
    Column("pibb_update", _I, "PI^BB update number"),
    Column("pibb_sample", _I, "sample of the update, -1 for the mean's own rollout"),
    Column("target_event", _S, "the event PI^BB refines toward"),
    Column("dmp_params", pa.list_(_F), "35 DMP parameters as commanded"),
    Column("dmp_clipped", _I, "control steps at which the trajectory was clipped to the joint limits"),
    Column("neuron", _I, "experience: the PMC neuron of the skill played; pibb: the neuron its refinement was bound to (-1)"),
    Column("skill_event", _S, "experience: the event the skill was bound to"),
    Column("repeat", _I, "experience repeat"),
    Column("chain_parent", _I, "experience: the episode whose end state this one starts from, -1 if none"),
    Column("detected_event", _S, "what the HIP detectors perceived (camera and felt contact)"),
    Column("true_event", _S, "the same classifier applied to the physics"),
    Column("reward", _F, "PI^BB progress toward target_event"),
    Column("toy_dx", _F, "m, physics"),
    Column("toy_dy", _F, "m, physics"),
    Column("toy_end_x", _F, "m, physics: where the toy came to rest"),
    Column("toy_end_y", _F, "m, physics"),
    Column("toy_end_z", _F, "m, physics"),
    Column("contact", _B, "physics: the tool came within contact_distance of the toy"),
    Column("min_tool_toy_distance", _F, "m, physics"),
    Column("felt_tool_toy_distance", _F, "m: closest approach of the tool to the toy where the first frame showed it"),
    Column("seen_before_x", _F, "m: toy position perceived before (NaN if unseen)"),
    Column("seen_before_y", _F, "m"),
    Column("seen_after_x", _F, "m: toy position perceived after (NaN if unseen)"),
    Column("seen_after_y", _F, "m"),
    Column("seen_contact", _B, "contact as perceived"),
    Column("final_seen_x", _F, "m: toy position perceived in the final frame alone (NaN if it does not place the toy)"),
    Column("final_seen_y", _F, "m"),
    Column("toy_in_reach", _B, "physics: the toy came to rest on the table in the reachable area"),
    Column("toy_at_rest", _B, "physics: the toy was at rest when the episode ended (mindseye.events.toy_at_rest)"),
    Column("settle_time", _F, "s the episode went on after the movement, holding its last target, until the toy rested"),
)

FETCH_COLUMNS: tuple[Column, ...] = (
    Column("split", _S, "train (at the placement centre, section 5.5) or test (a robot's test task)"),
    Column("test_task", _I, "the robot's test task (0 .. test_positions - 1), -1 in training"),
    Column("color", _S, f"the object's colour ({', '.join(COLORS)}), the scene's truth"),
    Column("detected_color", _S, "colour detected in the image before the action, empty if no object is seen there"),
    Column("object_x", _F, "m: where the object was placed"),
    Column("object_y", _F, "m"),
    Column("belief", _S, "Table 2 state before the action"),
    Column("action", _S, "Table 1 action"),
    Column("sequence", _S, "the path from Init, e.g. PR>AR>ML"),
    Column("depth", _I, "position of the action in its sequence (1 = first)"),
    Column("parent_episode", _I, "the episode of the previous action, -1 after Init"),
    Column("goal", _S, "the users' goal for the colour (left, right)"),
    Column("belief_after", _S, "Table 2 state after the action"),
    Column("reached", _B, "IK reached the target within tolerance"),
    Column("position_error", _F, "m, IK"),
    Column("object_dx", _F, "m, physics"),
    Column("object_dy", _F, "m, physics"),
    Column("object_after_x", _F, "m, physics: where the object ended"),
    Column("object_after_y", _F, "m"),
    Column("seen_after_x", _F, "m: where the image after the action shows the object (NaN if unseen)"),
    Column("seen_after_y", _F, "m"),
    Column("goal_reached", _B, "the action moved the object to the goal side"),
)

# A generic dataset's own columns: what any before/after dataset has, nothing of the two scenes.
GENERIC_COLUMNS: tuple[Column, ...] = (
    *(c for c in COMMON_COLUMNS if c.name not in ("phase", "skill")),
    Column("action", _S, "the action label (the task, or a chosen column of the source)"),
    Column("task", _S, "the source's task text, empty if it has none"),
    Column("split", _S, "train or test as the source says; empty: mindseye.learn holds out the last fifth"),
    Column("source_episode", _I, "the episode's index in the source dataset (-1 if it has none)"),
    Column("n_masks", _I, "masks on /camera/mask (0: the map channels come from colour bands)"),
)

INDEX_COLUMNS: dict[str, tuple[Column, ...]] = {
    "icub_tool": COMMON_COLUMNS + ICUB_COLUMNS,
    "fetch_sort": COMMON_COLUMNS + FETCH_COLUMNS,
    GENERIC: GENERIC_COLUMNS,
}


def index_schema(scene: str) -> pa.Schema:
    """The typed schema of ``index.parquet`` for ``scene``; a dataset of another scene is refused."""
    if scene not in INDEX_COLUMNS:
        raise KeyError(f"unknown scene {scene!r} (expected one of: {', '.join(INDEX_COLUMNS)})")
    return pa.schema([pa.field(c.name, c.type) for c in INDEX_COLUMNS[scene]])


# --- side tables ---------------------------------------------------------------------------------
SIDE_TABLES: dict[str, tuple[str, tuple[Column, ...]]] = {
    "skills": (
        "skills.parquet",
        (
            Column("individual", _I, "the infant"),
            Column("infant_events", _S, "events it detects"),
            Column("neuron", _I, "the PMC neuron the skill is bound to"),
            Column("event", _S, "the event the refined mean caused when it was bound"),
            Column("target_event", _S, "the event PI^BB refined toward"),
            Column("posture", _S, "the posture it was discovered from"),
            Column("pibb_updates", _I, "PI^BB updates used"),
            Column("reward", _F, "the mean's final reward toward target_event"),
            Column("converged", _B, "the mean reached the success criterion"),
            Column("babbling", _I, "the babbling rollout the refinement started from (its pibb episodes carry it)"),
            Column("dmp_params", pa.list_(_F), "35 DMP parameters of the skill"),
        ),
    ),
    "infants": (
        "infants.parquet",
        (
            Column("infant", _I, "the infant (hypothesis 1: one per n_events group and explored individual)"),
            Column("individual", _I, "the explored individual whose skills and experience episodes it has"),
            Column("n_events", _I, "how many events it detects (its age)"),
            Column("infant_events", _S, "the events it detects"),
            Column("neurons", pa.list_(_I), "the individual's PMC neurons it keeps (its skills), in order"),
        ),
    ),
}


def side_schema(name: str) -> pa.Schema:
    return pa.schema([pa.field(c.name, c.type) for c in SIDE_TABLES[name][1]])
