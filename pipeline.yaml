# mindseye pipeline configuration: every parameter of every stage.
# Profiles below are merged over this base; `quick` is used unless --profile says otherwise.
# Override any key on the command line:  mindseye collect --set collect.workers=1
default_profile: quick
seed: 0                      # root of every numpy.random.Generator of the run
data_dir: data               # relative to this file

collect:
  scene: icub_tool           # experiment 1 (paper section 4)
  dataset: icub_tool         # written to data_dir/<dataset>
  workers: 2                 # worker processes; one shard of episodes is one task
  shard_episodes: 4          # episodes per MCAP shard
  image_format: png          # png (foxglove.CompressedImage, lossless) | raw (foxglove.RawImage rgb8)
  postures: [tool_behind_toy, small_gap, large_gap, larger_gap]   # section 4.2
  moved_threshold: 0.01      # m; the toy moved when displaced at least this far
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
    toy_position: [0.47, -0.10]
    toy_radius: 0.025
    toy_half_height: 0.03
    toy_mass: 0.05           # kg
    tool_handle_length: 0.30
    tool_tip_size: [0.012, 0.06, 0.02]   # half extents: along the handle, across, up
    reach_x: 0.30            # reachable area: x < reach_x ...
    reach_half_width: 0.20   # ... and within this of the shoulder's y
    friction: 0.8
  babbling:                  # random smooth arm motions (replaced by DMP/PI^BB exploration later)
    rollouts_per_posture: 2
    duration: 3.0            # s
    control_dt: 0.02         # s between position targets
    image_rate: 10.0         # Hz
    segment: 0.75            # s between random waypoints
    amplitude: 0.3           # rad around the initial posture
  pc_map:                    # the PC map: colour filtering of the camera image (section 3.1)
    map_width: 32
    map_height: 24
    red_hue_max: 8           # OpenCV hue, 0-179
    green_hue: [40, 85]
    min_saturation: 120
    min_value: 50

learn:
  dataset: icub_tool

evaluate: {}

bench:
  repeats: 5
  physics_steps: 2000
  renders: 30
  messages: 200

profiles:
  quick: {}
  paper:
    collect:
      babbling:
        rollouts_per_posture: 10
        duration: 5.0
