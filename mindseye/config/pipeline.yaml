# mindseye pipeline configuration: every parameter of every stage, with its default value.
# (The defaults live in the config dataclasses of mindseye/config/; a test keeps this file equal to
# them. A config file of your own may hold any subset of keys: the rest keep their defaults.)
# Profiles below are merged over this base; `quick` is used unless --profile says otherwise.
# Override any key on the command line:  mindseye collect --set collect.workers=1
default_profile: quick
seed: 0                      # root of every numpy.random.Generator of the run
data_dir: data               # relative to this file (mindseye's own copy, used without one: to the working folder)

collect:
  scenes: [icub_tool, fetch_sort]   # experiment 1 (section 4) and 2 (section 5), each to data_dir/<scene>
  workers: 2                 # worker processes; one simulated infant or robot is one task
  shard_episodes: 200        # episodes per MCAP shard
  image_format: raw          # raw (foxglove.RawImage rgb8, in zstd chunks: smaller and cheaper than png, docs/benchmarks.md) | png (foxglove.CompressedImage)
  mcap_library: foxglove_sdk # the Rust foxglove-sdk MCAP writer | mcap (the pure-Python writer): the same files
  chunk_compression: zstd    # zstd | lz4 | none: the chunks' compression (`mindseye bench --encoding` chose zstd)
  chunk_level: 0             # zstd's level (0: the library's default, 3); another only with foxglove_sdk
  validate_messages: false   # check every JSON message against its channel's schema while writing (debugging)
  icub_tool:
    image_width: 320         # V1 is 320x240 in the paper (section 3.1)
    image_height: 240
    camera_fovy: 60.0        # degrees
    timestep: 0.002          # s
    kp: 30.0                 # N m / rad, arm position actuators
    kv: 3.0                  # N m s / rad
    table_top: 0.58          # m above the floor
    table_center: [0.42, -0.08]
    table_size: [0.30, 0.40] # half extents
    toy_position: [0.42, -0.10]
    toy_radius: 0.03
    toy_half_height: 0.025
    toy_mass: 0.1            # kg
    tool_handle_length: 0.22
    tool_handle_radius: 0.008
    tool_tip_size: [0.012, 0.06, 0.02]   # half extents: along the handle, across, up
    reach_x: 0.33            # reachable area: x < reach_x ...
    reach_half_width: 0.30   # ... and |y| below this: in front of the robot, where either hand reaches
    friction: 0.8
    rolling_friction: 0.0    # m, toy on table (0: MuJoCo's default, none); 0.003 stops a toppled toy but removes north and south
  infants:                   # hypothesis 1: an infant's age is the number of events it can detect
    explored: 2              # infants explored in the simulator, each detecting max(n_events) events ...
    n_events: [2, 3, 4, 5, 6]   # ... and each giving one infant per group (pull, touch, n - 2 of its moves)
  dmp:                       # equations 4-6
    n_basis: 4               # 4 shape parameters per joint: 7 goals + 28 shapes
    alpha_y: 25.0
    beta_y: 6.25             # alpha_y / 4: critically damped
    alpha_x: 4.0
    duration: 1.5            # s (tau)
    settle: 0.5              # s of holding the final target after tau
    width_overlap: 0.5
    goal: absolute           # absolute joint goals | relative: a displacement from the start (tried: docs/results.md)
    scaling: amplitude       # forcing term times g - y0 | none: the same shape from any start (tried: docs/results.md)
  pibb:                      # section 3.4
    n_samples: 10            # K
    eliteness: 10.0          # h
    decay: 0.9               # exploration shrinks by this per update
    max_updates: 6
    sample_success: 0.5      # done when the mean succeeds and this fraction of its K samples did too
    execution_noise: true    # samples and mean executed with the experience phase's motor noise
    mean_rollouts: 3         # the mean succeeds when most of its noisy rollouts cause the event
  exploration:
    n_neurons: 10            # PMC
    babbling_rollouts: 3000  # budget per infant (it stops once it owns every event it detects)
    goal_std: 0.25           # babbling goals around the start posture, a fraction of each joint's range ...
    goal_std_unit: range     # ... (range) or radians for every joint (rad)
    goal_margin: 0.1         # babbling goals keep this fraction of each joint's range from its limits
    weight_std: 100.0        # the shape term about the size of the spring term (alpha_y beta_y = 156)
    pibb_goal_std: 0.0       # PI^BB keeps the babbling DMP's goals and refines its shapes (section 4.4)
    pibb_weight_std: 30.0
    success_margin: 1.2      # reward the refined mean must reach (1 = the event's threshold)
    experience_repeats: 2     # learn holds the last repeat out to score the imagery
    experience_depth: 2      # 2: also every skill from where each skill left the scene
    settle_time: 2.0         # s at most after every movement, holding its last target until the toy rests
    motor_noise_goal: 0.02   # rad, execution noise in the experience phase
    motor_noise_weight: 5.0
    control_dt: 0.02         # s
    search_image_rate: 0.0   # Hz during babbling/PI^BB; 0: first and last frame only
    experience_image_rate: 10.0
  events:                    # HIP units (section 3.3)
    move_threshold: 0.03     # m
    nudge_threshold: 0.006   # m: a toy seen displaced this far was touched
    contact_gap_px: 1
    min_toy_pixels: 6
    occlusion_fraction: 0.8  # a red blob below this part of the toy's silhouette is partly hidden
    min_visible: 0.3         # a toy less visible than this is not located in that frame
    contact_visible: 0.5     # tool/toy masks touching count as contact if the toy is this visible
    felt_contact_margin: 0.001  # m: the tool (from the arm's joints) this close to the seen toy
    hidden_fraction: 0.9     # a toy unseen at the end is hidden (not gone) if the arm covers this much of it
    touch_reward_scale: 0.05 # m
    lost_reward: -5.0        # PI^BB reward of a rollout that loses the toy or diverges
    contact_distance: 0.001  # m: ground-truth contact, the tool this close to the toy
    rest_speed: 0.001        # m/s: every outcome is judged once the toy's mean speed over ...
    rest_window: 0.1         # ... the last this many seconds is below rest_speed (the toy is at rest)
    max_reward: 1.2          # PI^BB's graded reward stops growing here (no reward for throwing the toy)
  pc_map:                    # the PC map: colour filtering of the camera image (section 3.1)
    map_width: 32
    map_height: 24
    red_hue_max: 8           # OpenCV hue, 0-179
    green_hue: [40, 85]
    blue_hue: [100, 130]     # the Fetch's blue object (it renders at 116)
    min_saturation: 120
    min_value: 25
  fetch_sort:                # experiment 2: object classification on the Fetch (section 5)
    scene:
      image_width: 320
      image_height: 240
      camera_fovy: 60.0      # degrees (the model's 50 loses an object pushed 0.4 m aside)
      head_tilt: 45.0        # degrees, the head looks down at the table
      torso_lift: 0.0        # m
      timestep: 0.002        # s
      arm_kp: 3000.0         # N m / rad
      arm_damping: 100.0     # N m s / rad
      finger_kp: 30000.0     # N / m
      table_top: 0.4         # m
      table_center: [0.9, 0.0]
      table_size: [0.4, 0.75]          # half extents
      placement_center: [0.8, 0.0]     # the paper trains here ...
      placement_half_extents: [0.06, 0.1]   # ... and tests at random positions in this area
      object_shape: box      # box | cylinder
      object_half_size: 0.0225
      object_mass: 0.1       # kg
      friction: 0.6
      finger_friction: 1.0
    actions:                 # Table 1 through IK (mink + daqp)
      point: wrist           # wrist (MoveIt's default end-effector frame) | grip
      pitch: 30.0            # degrees below the horizontal, fixed gripper orientation
      position_tolerance: 0.01   # m: reached within this, or the action reports failure
      orientation_tolerance: 3.0 # degrees
      max_iterations: 300
      waypoint_iterations: 10
      step_limit: 0.2        # rad per IK iteration
      damping: 0.001
      solver: arm            # the same QP on the arm's joints alone, solved by daqp | mink: mink.solve_ik, the other DOFs frozen
      posture_cost: 0.01
      path: cartesian        # cartesian (straight gripper path) | joint
      duration: 2.0          # s per action
      turn: 0.5
      clearance: 0.1         # m: all but ML/MR (and all out of Init) pass this high over start and target
      settle: 0.5            # s
      retreat: 0.15          # m: after ML/MR the gripper backs off this far, out of the camera's view
      retreat_duration: 1.0  # s
      control_dt: 0.02       # s
      gripper_opening: 0.1   # m
    robots: 1                # simulated robots (seeds)
    exhaustive_depth: 2      # training at the centre: every action sequence up to this length from Init
    random_sequences: 4      # training: random sequences per colour
    random_length: 3
    test_positions: 10       # test tasks per robot (section 5.5), colours alternating red, blue
    test_depth: 2            # at a test task: sequences up to this length from Init, every action first ...
    test_then: [ML, MR]      # ... then only these (the X>M pairs: what was possible at each test); []: every action
    placement_noise: 0.005   # m: std of the object's placement around the centre, per trial
    motor_noise: 0.003       # m: std per axis of the target the arm is sent to
    moved_threshold: 0.05    # m; less along x and y is "not moved"
    min_object_pixels: 6     # fewer red or blue pixels: no object seen
    occlusion_fraction: 0.8  # a blob below this part of the object's silhouette is partly hidden
    locate_tolerance: 0.02   # m: a perceived position this close to the true one locates the object
    goals: {red: left, blue: right}   # the users' goals: colour -> side

learn:                       # offline, from the datasets only (no simulator)
  datasets: [icub_tool, fetch_sort]   # folders under data_dir; models go to data_dir/<models>/<dataset>/
  models: models             # another folder name keeps models of other settings side by side (evaluate reads it too)
  workers: 2                 # worker processes; one explored infant (all its derived infants) or robot is one task
  variants: [paper, ours]    # paper: the paper's Q inputs, eta and starts | ours: the q and planning settings below
  map_width: 32              # the PC map the connections learn on (the imagery is scored at 32x24 whatever this is)
  map_height: 24
  hebbian:                   # equation 1, affordance (iCub C2 and C1, Fetch C1)
    eta: 0.15
    rule: instar             # instar: gated by the PMC unit, toward the situation | printed: as the paper prints it
    order: shuffled          # the examples' order: shuffled by the individual's generator | logged (the paper variant)
  imagery:                   # equation 2: what an action will do, imagined (PFC.1)
    kind: kernel             # kernel: a distribution over the action's nearest outcomes, shrunk to its mean shift
                             # where nothing near was seen, its bandwidth chosen by leave-one-out (docs/imagery.md) |
                             # relative: the action's nearest transitions carried to where the objects are |
                             # situated: a Kohonen unit per situation prototype x action | action: the paper's unit per action
    bandwidths: [0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0]    # kernel: its validation chooses the bandwidth (a ratio
                                                          # to the nearest distance) from these ...
    reaches: [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0]   # ... and the reach (cells) from these
    outcomes: 8              # kernel: the action's nearest transitions its distribution holds at most
    neighbours: 1            # relative: the nearest transitions averaged (1, 3, 5 measured: docs/imagery.md)
    carry: rigid             # relative: a channel the neighbour only moved shifts the situation's own map | after: its next map carried
    rigid_iou: 0.8           # relative, rigid: "only moved" = its next map is its map shifted to this IoU (occupied cells)
    same_situation: 1.0      # relative, sampled planning: a situation's repeats lie within this many cells of the nearest
    spread: axes             # relative, kernel: the neighbour distance's spread, column and row std | tilt: and their covariance
    eta: 2.0                 # the paper's value (action, situated) ...
    winner_activation: 0.25  # ... with a_win 0.25: eta * a_win = 0.5 <= 1, a running average (1: the last seen)
    new_situation: 0.3       # situated: relative L1 distance beyond which a situation gets its own prototype
    max_prototypes: 256      # situated
    occupied: 0.25           # scoring: a map cell is occupied at this filled fraction (binary IoU)
    moved_cells: 1.0         # scoring, datasets without physics: "moved" = a centroid moved this many cells
  q:                         # equation 3, with the standard target r + gamma max Q(s')
    eta: 0.0001              # the paper's value, for its 320x240 maps ...
    gamma: 0.8
    reference_cells: 76800   # ... map inputs scaled by sqrt(76800 / map cells): the same step at any resolution
    input: blocks            # ours: each block of unit norm, belief x colour | paper: the map (scaled) and the units as they are
    conjunction: only        # blocks: belief x colour instead of the belief and colour blocks | with: beside them | none: the blocks alone
    step: normalised         # ours: alpha / |x|^2, Q(s, a) moves alpha of the way to its target | fixed: eta
    alpha: 0.5               # the normalised step: a running average weighting its newest target by half
  choice:
    temperature: 0.1         # softmax over the PMC activation (affordance + Q)
  goal:                      # PFC.2
    fraction: 0.5            # of the toy's (object's) channel inside the goal region of the map
    side_offset: 0.15        # m: the Fetch's left / right goal regions begin this far from the placement centre
  planning:                  # training in imagination (section 4.6)
    max_steps: 3             # actions per trial: a two-skill plan and one spare
    cycles: 10               # hypothesis 1 and experiment 2
    cycles_h2: [2, 4, 6, 8, 10]   # hypothesis 2: the 6-event infants' training cycles
    cycles_converged: 100    # the cap of the training to convergence (both strategies, both experiments)
    patience: 10             # converged: the greedy policy unchanged for 10 cycles after the first reward
    curve: [1, 2, 5, 10, 20, 50, 100]   # learning-curve checkpoints along the converged run
    train_starts: all        # ours: train from all four postures (Fig. 6) | tests: the two test situations
    imagined: expected       # ours: expected (Q's target the expectation over the imagined outcomes) | nearest (the
                             # imagery's one image, or its mean) | sampled (one outcome drawn; measured: docs/results.md)
    successor: likeliest     # expected: a trial goes on from the likeliest outcome | drawn (by its probability)

evaluate:                    # the experiments in the simulator, with the learn stage's models (and its learning config)
  datasets: [icub_tool, fetch_sort]   # with their models under data_dir/<learn.models>/<dataset>/
  workers: 2                 # worker processes; one explored infant (all its derived infants) or robot is one task
  run: ""                    # results to data_dir/results/<run>/; "": the profile's name
  strategies: [reactive, planning]    # experiment 1 (experiment 2 is planning only, section 5.5)
  motor_noise: true          # skills run with the exploration's motor noise (iCub experience, Fetch motor_noise)
  record_individuals: 2      # per group: individuals whose tests the Rerun recording shows step by step
  replays: 5                 # each skill replayed this often from every posture: logged vs simulated (0: skip)
  replay_robots: 5           # experiment 2: robots whose actions are replayed from their test starts (0: none)
  replay_tasks: 2            # ... and their first test tasks replayed, each from its start and after each first action
  curves: true               # learning curves at learn.planning.curve's checkpoints (greedy tests): experiment 1 on
                             # the largest n_events group, planning and reactive; experiment 2 on the first robots
  curve_robots: 10           # experiment 2's learning curve: this many robots (10 simulated tests per checkpoint)
  reactive_converged: [ours] # variants whose reactive strategy also trains to convergence (the paper's: fixed cycles) ...
  reactive_converged_infants: curve   # ... on the curve's infants (largest n_events group) | all (~20 CPU s per infant)
  curve_levels: [0.5, 0.8]   # success levels of the report's cost-to-level table
  margin: 0.10               # "appear identical" when the paired difference's interval lies within this
  level: 0.95                # confidence level of every interval

executor:                    # where every stage's tasks (one infant, robot, individual) run
  kind: process              # process (a local pool of `workers` processes) | ray (pip install -e ".[ray]")
  address: ""                # ray: "" a local instance of `workers` CPUs (or $RAY_ADDRESS), "auto", "ray://head:10001"

bench:
  repeats: 5
  physics_steps: 2000
  renders: 30
  rollouts: 10               # DMP rollouts per measurement (babbling and experience)
  scaling_rollouts: 30       # babbling budget per infant in the collect-scaling, memory and learn runs (0: skip)
  learn_episodes: 200        # episodes of the smaller synthetic dataset of the learn memory figure (and 4x that)

profiles:
  quick: {}
  medium:                    # a third of the paper's population: 10 infants per group, 20 robots (~45 min here)
    collect:
      infants:
        explored: 10
      pibb:
        max_updates: 10
      exploration:
        experience_repeats: 3
      fetch_sort:
        robots: 20
        random_sequences: 10
        random_length: 4
  paper:
    collect:
      infants:
        explored: 30         # 30 infants per group (section 4.6); hypothesis 2 uses the 6-event ones
      pibb:
        max_updates: 10
      exploration:
        experience_repeats: 3
      fetch_sort:
        robots: 100          # section 5.5
        random_sequences: 10
        random_length: 4
