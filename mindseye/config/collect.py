"""Configuration of the collect stage (the ``collect:`` section of pipeline.yaml).

Every dataclass here is frozen and is the single source of its defaults: ``pipeline.yaml`` lists the
same values for the reader's benefit, and a test checks that the two agree. The iCub's settings are
at the top level of the section (experiment 1), the Fetch's under ``fetch_sort`` (experiment 2).
Nothing here imports a simulator: ``learn`` and ``evaluate`` read these from a dataset's
``config.yaml`` without MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from mindseye.config.params import param
from mindseye.vocab import ACTIONS, COLORS, SCENES

__all__ = [
    "ActionConfig",
    "CollectConfig",
    "DMPConfig",
    "EventConfig",
    "ExplorationConfig",
    "FetchSceneConfig",
    "ICubToolSceneConfig",
    "InfantsConfig",
    "PCMapConfig",
    "PIBBConfig",
    "SortingConfig",
    "control_substeps",
]


def control_substeps(control_dt: float, timestep: float) -> int:
    """Physics steps per control period: ``control_dt / timestep``, which must be a whole number.

    The one place this arithmetic is done; the configs check it when they are built.
    """
    n = control_dt / timestep
    if abs(n - round(n)) > 1e-6 or round(n) < 1:
        raise ValueError(f"{control_dt} s is not a whole number of physics steps of {timestep} s")
    return int(round(n))


# --- perception ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class PCMapConfig:
    """Resolution of the PC map and the HSV bands of its colours (OpenCV ranges: H 0-179): the iCub's
    green tool and red toy, the Fetch's red or blue object."""

    map_width: int = param(32, ge=1, le=4096)
    map_height: int = param(24, ge=1, le=4096)
    # Red wraps around hue 0: a pixel is red when H <= red_hue_max or H >= 180 - red_hue_max.
    red_hue_max: int = param(8, ge=0, le=89)
    green_hue: tuple[int, int] = param((40, 85), ge=0, le=179)
    blue_hue: tuple[int, int] = param((100, 130), ge=0, le=179)  # the Fetch's blue object renders at H 116
    min_saturation: int = param(120, ge=0, le=255)
    min_value: int = param(25, ge=0, le=255)

    def __post_init__(self) -> None:
        for key, (lo, hi) in (("green_hue", self.green_hue), ("blue_hue", self.blue_hue)):
            if lo > hi:
                raise ValueError(f"{key}: expected [low, high], got {[lo, hi]}")
        red = (self.red_hue_max, 180 - self.red_hue_max)  # red is outside this open interval
        if (
            self.blue_hue[0] <= red[0]
            or self.blue_hue[1] >= red[1]
            or not (self.blue_hue[0] > self.green_hue[1] or self.blue_hue[1] < self.green_hue[0])
        ):
            raise ValueError(f"blue_hue: {list(self.blue_hue)} overlaps the red or the green band")


@dataclass(frozen=True)
class EventConfig:
    """Thresholds of the HIP event detectors and of the reward (section 3.3)."""

    move_threshold: float = param(0.03, gt=0.0)  # m: a displacement at least this long is a move
    nudge_threshold: float = param(0.006, ge=0.0)  # m: a visible displacement this long implies contact
    contact_gap_px: int = param(1, ge=0)  # tool and toy masks this close in a frame count as contact
    min_toy_pixels: int = param(6, ge=1)  # fewer red pixels than this: the toy is not seen
    occlusion_fraction: float = param(0.8, gt=0.0, le=1.0)  # a blob below this part of the silhouette is occluded
    min_visible: float = param(0.3, ge=0.0, le=1.0)  # a toy less visible than this is not located
    contact_visible: float = param(0.5, ge=0.0, le=1.0)  # masks touching count as contact if the toy is this visible
    felt_contact_margin: float = param(0.001, ge=0.0)  # m: tool this close to the seen toy is contact
    hidden_fraction: float = param(0.9, gt=0.0, le=1.0)  # a toy unseen at the end is hidden if this much of it is covered
    touch_reward_scale: float = param(0.05, gt=0.0)  # m: reward decay of the tool-toy distance for touch
    lost_reward: float = param(-5.0)  # reward of a rollout that loses the toy or diverges: below any push the wrong way
    contact_distance: float = param(0.001, ge=0.0)  # m: ground-truth contact, the tool this close to the toy
    # Every outcome is judged once the toy is at rest: its mean speed over the last rest_window s below
    # rest_speed (a mean over a window, so that the contact solver's jitter of a toy lying still does not count).
    rest_speed: float = param(1e-3, gt=0.0)  # m/s
    rest_window: float = param(0.1, gt=0.0)  # s
    # PI^BB's graded reward stops growing here: an event caused with this margin is caused; more is
    # no better (a toy thrown deep into the reachable area is no better a pull than one placed there).
    max_reward: float = param(1.2, ge=1.0)


# --- experiment 1: the iCub tool-use scene ----------------------------------------------------
@dataclass(frozen=True)
class ICubToolSceneConfig:
    """Geometry and physics of the tool-use scene (lengths in metres, angles in degrees)."""

    image_width: int = param(320, ge=16, le=4096)
    image_height: int = param(240, ge=16, le=4096)
    camera_fovy: float = param(60.0, gt=1.0, lt=179.0)
    timestep: float = param(0.002, gt=0.0, le=0.01)  # s, physics step
    kp: float = param(30.0, gt=0.0)  # N m / rad, arm position gain
    kv: float = param(3.0, ge=0.0)  # N m s / rad, arm velocity damping of the actuators
    table_top: float = param(0.58, gt=0.3, lt=0.8)  # height of the table surface
    table_center: tuple[float, float] = (0.42, -0.08)
    table_size: tuple[float, float] = param((0.30, 0.40), gt=0.0)  # half extents along x, y
    toy_position: tuple[float, float] = (0.42, -0.10)  # x, y on the table
    toy_radius: float = param(0.03, gt=0.0)
    toy_half_height: float = param(0.025, gt=0.0)
    toy_mass: float = param(0.1, gt=0.0)  # kg
    tool_handle_length: float = param(0.22, gt=0.05, le=0.6)
    tool_handle_radius: float = param(0.008, gt=0.0, le=0.05)
    tool_tip_size: tuple[float, float, float] = param((0.012, 0.06, 0.02), gt=0.0)  # half extents
    reach_x: float = param(0.33, gt=0.0)  # the reachable area is x < reach_x on the table ...
    reach_half_width: float = param(0.30, gt=0.0)  # ... and |y| < reach_half_width (either hand)
    friction: float = param(0.8, gt=0.0)
    # m: the toy's rolling friction on the table (0: none, MuJoCo's default, with which a toppled
    # cylinder rolls on until it stops at the settle time or leaves the table). At 3 mm a toy on its
    # side rolling at 0.15 m/s stops within 0.5 s, 1.6 cm on (tests/collect/test_icub_scene.py), but
    # north and south then almost never happen in babbling (docs/results.md): off.
    rolling_friction: float = param(0.0, ge=0.0)

    def __post_init__(self) -> None:
        (tx, ty), (sx, sy), (x, y) = self.table_center, self.table_size, self.toy_position
        if not (abs(x - tx) < sx and abs(y - ty) < sy):
            raise ValueError(f"toy_position: {list(self.toy_position)} is not on the table")


@dataclass(frozen=True)
class InfantsConfig:
    """The simulated infants of hypothesis 1: one group per entry of ``n_events``, the number of
    events an infant can detect (its age).

    ``explored`` infants are explored in the simulator, each detecting ``max(n_events)`` events; every
    one of them gives one infant per group by keeping the skills of pull, touch and ``n - 2`` of its
    moves drawn at random (exactly the skills and experience an ``n``-event infant with the same seed
    would have found: see docs/model-notes.md and ``collect.experiments.icub_tool``).
    """

    explored: int = param(2, ge=1)
    n_events: tuple[int, ...] = param((2, 3, 4, 5, 6), ge=2, le=6)

    def __post_init__(self) -> None:
        if not self.n_events or len(set(self.n_events)) != len(self.n_events):
            raise ValueError(f"n_events: expected distinct group sizes, got {list(self.n_events)}")


@dataclass(frozen=True)
class DMPConfig:
    """Gains, duration and basis functions of the arm DMPs (section 3.4, equations 4-6)."""

    n_basis: int = param(4, ge=1)
    alpha_y: float = param(25.0, gt=0.0)
    beta_y: float = param(6.25, gt=0.0)  # alpha_y / 4: critically damped
    alpha_x: float = param(4.0, gt=0.0)  # x(tau) = exp(-alpha_x): the forcing term is 2% left at the end
    duration: float = param(1.5, gt=0.0)  # s, tau
    settle: float = param(0.5, ge=0.0)  # s the rollout goes on after tau, holding the final target
    width_overlap: float = param(0.5, gt=0.0)  # neighbouring bases cross at this fraction of their peak
    # What the 7 goal parameters are: absolute joint angles, or a displacement from the start
    # (g = y0 + goal), so that a skill is the same movement from wherever it starts.
    goal: Literal["absolute", "relative"] = "absolute"
    # The forcing term is scaled by the movement's amplitude g - y0 (Ijspeert et al.) or not (the
    # shape is then the same joint acceleration profile from wherever the movement starts).
    scaling: Literal["amplitude", "none"] = "amplitude"


@dataclass(frozen=True)
class PIBBConfig:
    """PI^BB (section 3.4): K samples per update, eliteness h, exploration decay, update budget."""

    n_samples: int = param(10, ge=2)  # K, as in the paper
    eliteness: float = param(10.0, gt=0.0)  # h
    decay: float = param(0.9, gt=0.0, le=1.0)  # exploration std is multiplied by this after each update
    max_updates: int = param(6, ge=1)
    # The mean is done when its own rollouts succeed and at least this fraction of the update's K
    # samples did too (0: the mean alone decides, the paper's literal criterion).
    sample_success: float = param(0.5, ge=0.0, le=1.0)
    # Samples and mean are executed with the experience phase's motor noise (exploration.motor_noise_*),
    # so that a skill is accepted under the noise it will be replayed with (false: exactly as drawn).
    execution_noise: bool = True
    # The mean's rollouts per update: it succeeds when more than half of them cause the target event.
    mean_rollouts: int = param(3, ge=1)


@dataclass(frozen=True)
class ExplorationConfig:
    """Budgets and noise of the three phases of an infant (babbling, PI^BB, experience)."""

    n_neurons: int = param(10, ge=1)  # PMC neurons (section 4.3)
    babbling_rollouts: int = param(3000, ge=1)  # budget per infant
    goal_std: float = param(0.25, ge=0.0)  # babbling goals around the start posture: a fraction of each joint's range ...
    goal_std_unit: Literal["range", "rad"] = "range"  # ... or radians, the same for every joint
    goal_margin: float = param(0.1, ge=0.0, lt=0.5)  # babbling goals keep this fraction of each joint's range from its limits
    weight_std: float = param(100.0, ge=0.0)  # babbling shape weights
    pibb_goal_std: float = param(0.0, ge=0.0)  # initial PI^BB exploration of the goals (rad; 0: kept, section 4.4) ...
    pibb_weight_std: float = param(30.0, ge=0.0)  # ... and of the shape weights
    success_margin: float = param(1.2, gt=0.0)  # reward the mean must reach (1 = event threshold)
    experience_repeats: int = param(2, ge=1)  # learn holds the last repeat out to score the imagery
    experience_depth: int = param(2, ge=1, le=2)
    settle_time: float = param(2.0, ge=0.0)  # s at most after every movement, the arm held still, for the toy to rest
    motor_noise_goal: float = param(0.02, ge=0.0)  # rad, per execution in the experience phase
    motor_noise_weight: float = param(5.0, ge=0.0)
    control_dt: float = param(0.02, gt=0.0, le=0.2)  # s between DMP targets
    search_image_rate: float = param(0.0, ge=0.0)  # Hz during babbling and PI^BB (0: first and last frame)
    experience_image_rate: float = param(10.0, ge=0.0)  # Hz during experience

    @property
    def settle_steps(self) -> int:
        """The settle time in control steps: at most this many after a movement, for the toy to rest."""
        return int(round(self.settle_time / self.control_dt))


# --- experiment 2: the Fetch object-classification scene ----------------------------------------
@dataclass(frozen=True)
class FetchSceneConfig:
    """Geometry and physics of the Fetch scene (lengths in metres, angles in degrees)."""

    image_width: int = param(320, ge=16, le=4096)
    image_height: int = param(240, ge=16, le=4096)
    camera_fovy: float = param(60.0, gt=1.0, lt=179.0)  # degrees; the model has 50, too narrow for an object pushed 0.4 m aside
    head_tilt: float = param(45.0, ge=-43.5, le=83.0)  # head_tilt_joint angle (its range is -0.76..1.45 rad)
    torso_lift: float = param(0.0, ge=0.0, le=0.3861)  # m: fixed torso height (0 = the gymnasium envs' rest)
    timestep: float = param(0.002, gt=0.0, le=0.01)  # s, physics step
    arm_kp: float = param(3000.0, gt=0.0)  # N m / rad, arm position gain
    arm_damping: float = param(100.0, ge=0.0)  # N m s / rad, viscous damping of the arm joints
    finger_kp: float = param(30000.0, gt=0.0)  # N / m, finger position gain (the gymnasium envs' value)
    table_top: float = param(0.40, gt=0.1, lt=1.0)  # height of the table surface
    table_center: tuple[float, float] = (0.90, 0.0)
    table_size: tuple[float, float] = param((0.40, 0.75), gt=0.0)  # half extents along x, y
    placement_center: tuple[float, float] = (0.80, 0.0)  # x, y of the training position (the "centre")
    placement_half_extents: tuple[float, float] = param((0.06, 0.10), ge=0.0)  # test positions are drawn here
    object_shape: Literal["box", "cylinder"] = "box"
    object_half_size: float = param(0.0225, gt=0.005, le=0.1)  # half edge of the box / radius and half height of the cylinder
    object_mass: float = param(0.1, gt=0.0)  # kg
    friction: float = param(0.6, gt=0.0)  # object-table sliding friction
    finger_friction: float = param(1.0, gt=0.0)  # gripper-object sliding friction

    def __post_init__(self) -> None:
        (tx, ty), (sx, sy) = self.table_center, self.table_size
        (px, py), (hx, hy) = self.placement_center, self.placement_half_extents
        margin = self.object_half_size
        if not (
            px - hx - margin >= tx - sx
            and px + hx + margin <= tx + sx
            and py - hy - margin >= ty - sy
            and py + hy + margin <= ty + sy
        ):
            raise ValueError("placement_center: the placement area is not on the table")


@dataclass(frozen=True)
class ActionConfig:
    """How an action of Table 1 is solved and executed (lengths in metres, angles in degrees, times in s).

    The gripper point is the ``wrist`` site, the origin of ``wrist_roll_link``: the frame that
    Fetch's MoveIt interface (moveit_python's ``MoveGroupInterface.moveToPose``) poses by default,
    and so most likely the frame of the paper's MoveIt targets. The fingers are 0.13-0.2 m beyond it.

    The gripper keeps one orientation for every action: its x axis (out of the fingers) points
    forward and ``pitch`` below the horizontal, the fingers side by side along y. From the approach
    targets (the wrist 0.15 m behind and 0.1 m above the object) the default 30 degrees aims the
    fingers at the object (straight at it would be atan(0.1 / 0.15) = 33.7 degrees) and keeps the
    fingertips about 1 cm above the table, so a sideways sweep (ML, MR) from there pushes it.
    """

    point: Literal["wrist", "grip"] = "wrist"  # the site the targets of Table 1 refer to
    pitch: float = param(30.0, ge=-90.0, le=90.0)  # degrees below the horizontal
    position_tolerance: float = param(0.01, gt=0.0)  # m: reached within this (moveit_python's default)
    orientation_tolerance: float = param(3.0, gt=0.0)  # degrees
    max_iterations: int = param(300, ge=1)  # IK iterations of a full solve
    waypoint_iterations: int = param(10, ge=1)  # IK iterations per waypoint of a Cartesian path
    step_limit: float = param(0.2, gt=0.0)  # rad: largest joint change per IK iteration
    damping: float = param(1e-3, ge=0.0)  # Levenberg-Marquardt damping of the QP
    # the QP of the arm's joints alone (daqp) | mink.solve_ik over every DOF, the others frozen: the same joints
    solver: Literal["arm", "mink"] = "arm"
    posture_cost: float = param(1e-2, ge=0.0)  # pull of the redundant DOF towards READY_POSTURE
    path: Literal["cartesian", "joint"] = "cartesian"  # how the arm gets there; see execute_action
    duration: float = param(2.0, gt=0.0)  # s: time to move from the current pose to the target
    turn: float = param(0.5, gt=0.0, le=1.0)  # fraction of a Cartesian move over which the gripper turns
    clearance: float = param(0.1, ge=0.0)  # m: non-move actions (and all out of Init) pass this high over start and target
    settle: float = param(0.5, ge=0.0)  # s: holding the solution afterwards, so the object comes to rest
    retreat: float = param(0.15, ge=0.0)  # m: after ML and MR the gripper backs off this far (-x), out of the camera's view
    retreat_duration: float = param(1.0, gt=0.0)  # s: time of that retreat
    control_dt: float = param(0.02, gt=0.0)  # s between interpolated position targets
    gripper_opening: float = param(0.1, ge=0.0, le=0.1)  # m between the fingers while acting

    def __post_init__(self) -> None:
        if self.control_dt > self.duration:
            raise ValueError(f"control_dt: {self.control_dt} is longer than the duration {self.duration}")
        for key, duration in (("duration", self.duration), ("retreat_duration", self.retreat_duration)):
            try:
                control_substeps(duration, self.control_dt)
            except ValueError:
                raise ValueError(f"{key}: {duration} s is not a whole number of control periods of {self.control_dt} s") from None


@dataclass(frozen=True)
class SortingConfig:
    """The Fetch experiment: scene, actions, what the robots try, how they see, and the users' goals.

    Every robot explores at the placement centre, where the paper trains (section 5.5), with its own
    seed: the object is placed there with ``placement_noise`` and every action is executed with
    ``motor_noise``, so two robots have different experience (section 5.4). Its ``test_positions``
    test tasks are drawn uniformly in the placement area, the colours alternating red, blue, ...
    (section 5.5: 10 tests per robot, half of them per colour).
    """

    scene: FetchSceneConfig = field(default_factory=FetchSceneConfig)
    actions: ActionConfig = field(default_factory=ActionConfig)
    robots: int = param(1, ge=1)
    exhaustive_depth: int = param(2, ge=0, le=4)  # training: every sequence up to this length from Init, per colour
    random_sequences: int = param(4, ge=0)  # training: random sequences per colour
    random_length: int = param(3, ge=1)
    test_positions: int = param(10, ge=0)  # test tasks per robot (a position and a colour each)
    test_depth: int = param(2, ge=0, le=4)  # at a test task: sequences up to this length from Init ...
    # ... every action first, then only these after it (the sorting tasks end with a move: the X>M pairs,
    # 16 per task, so that evaluate knows what was possible at each test; empty: every action)
    test_then: tuple[str, ...] = ("ML", "MR")
    placement_noise: float = param(0.005, ge=0.0)  # m: std of the object's placement around the centre, per trial
    motor_noise: float = param(0.003, ge=0.0)  # m: std (per axis) of the error of the gripper-point target the arm is sent to
    moved_threshold: float = param(0.05, gt=0.0)  # m: a shorter displacement is "not moved"
    min_object_pixels: int = param(6, ge=1)  # fewer red or blue pixels than this: no object seen
    occlusion_fraction: float = param(0.8, gt=0.0, le=1.0)  # an object blob below this part of its silhouette is partly hidden
    locate_tolerance: float = param(0.02, gt=0.0)  # m: a perceived position this close to the true one locates the object
    goals: dict[str, Literal["left", "right"]] = field(default_factory=lambda: {"red": "left", "blue": "right"})

    def __post_init__(self) -> None:
        bad = [a for a in self.test_then if a not in ACTIONS]
        if bad:
            raise ValueError(f"test_then: unknown action {bad[0]!r} (expected some of: {', '.join(ACTIONS)})")
        unknown = [c for c in self.goals if c not in COLORS]
        if unknown:
            raise ValueError(f"goals: unknown colour {unknown[0]!r} (expected some of: {', '.join(COLORS)})")


# --- the stage ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CollectConfig:
    """Which scenes to explore and how."""

    scenes: tuple[Literal["icub_tool", "fetch_sort"], ...] = SCENES  # each to data_dir/<scene>
    workers: int = param(2, ge=1, le=64)  # worker processes; one infant or robot is one task
    shard_episodes: int = param(200, ge=1)  # episodes per MCAP shard
    image_format: Literal["png", "raw"] = "raw"  # raw: foxglove.RawImage rgb8 in zstd chunks (lossless)
    mcap_library: Literal["foxglove_sdk", "mcap"] = "foxglove_sdk"  # the Rust writer | the pure-Python one
    # The chunks' compression, chosen by `mindseye bench --encoding` (docs/benchmarks.md): zstd at its
    # default level (0: the library's, 3) is the cheapest whose paper-profile dataset stays within 20 GB.
    chunk_compression: Literal["zstd", "lz4", "none"] = "zstd"
    chunk_level: int = param(0, ge=0, le=22)  # zstd's level; 0 for the library's default; only foxglove_sdk takes another
    validate_messages: bool = False  # check every JSON message against its schema while writing (debugging)
    icub_tool: ICubToolSceneConfig = field(default_factory=ICubToolSceneConfig)
    infants: InfantsConfig = field(default_factory=InfantsConfig)
    dmp: DMPConfig = field(default_factory=DMPConfig)
    pibb: PIBBConfig = field(default_factory=PIBBConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    events: EventConfig = field(default_factory=EventConfig)
    pc_map: PCMapConfig = field(default_factory=PCMapConfig)
    fetch_sort: SortingConfig = field(default_factory=SortingConfig)

    def __post_init__(self) -> None:
        if not self.scenes or len(set(self.scenes)) != len(self.scenes):
            raise ValueError(f"scenes: expected distinct scene names, got {list(self.scenes)}")
        if self.chunk_level and (self.chunk_compression != "zstd" or self.mcap_library != "foxglove_sdk"):
            raise ValueError(
                f"chunk_level: {self.chunk_level} is a zstd level for the foxglove_sdk writer "
                f"(here {self.chunk_compression} with {self.mcap_library}): leave it 0"
            )
        # A control period is a whole number of physics steps (the rollouts step n at a time).
        for key, dt, step in (
            ("exploration.control_dt", self.exploration.control_dt, self.icub_tool.timestep),
            ("fetch_sort.actions.control_dt", self.fetch_sort.actions.control_dt, self.fetch_sort.scene.timestep),
        ):
            try:
                control_substeps(dt, step)
            except ValueError as exc:
                raise ValueError(f"{key}: {exc}") from None
        if self.exploration.success_margin > self.events.max_reward:
            raise ValueError(
                f"exploration.success_margin: {self.exploration.success_margin} is above events.max_reward "
                f"({self.events.max_reward}), the most a rollout can earn: no skill could succeed"
            )
        # An explored infant needs a neuron for each event it detects: with fewer, it would stop
        # before an infant detecting fewer events, and derived infants would differ from explored ones.
        if self.exploration.n_neurons < max(self.infants.n_events):
            raise ValueError(
                f"exploration.n_neurons: {self.exploration.n_neurons} PMC neurons cannot bind the "
                f"{max(self.infants.n_events)} events of infants.n_events"
            )
