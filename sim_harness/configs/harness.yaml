# The simulated robot (python -m sim_harness run, and the training environments): robot.yaml with only what the
# harness changes, the device endpoints replaced by the harness's twins and the `sim` and `harness` sections
# added. The loader applies `extends` (firmware_py/config.py): these keys over robot.yaml's, a mapping merged key
# by key, a value or a list replaced; each relative path from the folder of the file that names it; then the one
# validation. Units are in the key names; angles in radians.
extends: ../../firmware_py/configs/robot.yaml

rates:
  tick_spin_ms: 2                # real-time runs (make soak): 2 ms of polling per tick, ~10 % of a core
  lock_memory: false             # make soak turns it on (tests run many daemons in one process)
  loop_cpus: []                  # this 2-core VM is shared: no pinning (robot.yaml pins a 4-core board)

localization:
  intrinsics_file: intrinsics_sim_640x480.yaml   # the simulated camera's own calibration
  worker_cpus: []

controller:
  kind: los                      # policy | los | gait (python -m sim_harness run --controller overrides)

devices:
  camera: {kind: harness, device: "", fps: 10}   # MuJoCo renders head_cam at robot.yaml's size, at this rate
  pan: {port: twin, timeout_s: 0.2}  # the pty twin answers from a Python thread: slack for a loaded CI machine
  joints: {port: twin}           # the harness puts its Maestro twin's pty here

logging:
  run_root_dir: ../../runs       # the checkout's runs/ (from this file's folder, wherever the command runs)

sim:                             # training episodes (paper section 3.1 ranges)
  episode_max_s: 60.0            # 4-5 m at 0.27 m/s take ~17-20 s; a start 2 m off heading away ~20 s more
  off_track_m: 3.0
  line_y_m: [-1.5, 1.5]
  sine_a_m: [0.2, 1.0]
  sine_w_rad_m: [1.5708, 3.1416]
  sine_phi_m: [-1.5, 1.5]
  circle_r_m: [1.5, 3.0]
  target_distance_m: [4.0, 5.0]
  start: around_path             # up to 2 m off the path, any heading (paper: (0, 0) heading +x)
  start_offset_m: [-2.0, 2.0]
  start_heading_rad: [-3.1416, 3.1416]
  boards_in_view: true           # start where a board is keepable; end the episode after fix_stop_after_s without one
  randomization:                 # per-episode perturbations for training (sim_harness/perturb.py); off = nominal
    enabled: false
    lateral_friction: [0.5, 1.5]   # × sideways wheel friction μ 1.0
    axial_friction: [0.5, 1.5]     # × rolling friction μ 0.02 along the module
    mass: [0.8, 1.3]               # × every module's mass and inertia
    servo_speed: [0.6, 1.2]        # × joint servo no-load speed 7.5 rad/s
    servo_torque: [0.6, 1.2]       # × joint servo stall torque 1.6 N·m
    joint_zero_error_rad: [0.0, 0.05]  # largest |true − commanded zero| of a joint, rad (fixed seeded pattern)
    camera_latency_s: [0.0, 0.12]  # exposure to arrival at the daemon, s
    camera_fps: [10, 30]           # frames per second
    pose_noise_m: [0.0, 0.02]      # σ of each fix's head x and y, m

harness:
  start: [0.0, 0.0, 0.0]         # head x_m, y_m, yaw_rad
  duration_s: 40.0
  seed: 0
  faults: ""
  maestro_board:                 # the simulated board set up as docs/devices.md asks (the twin's default: factory)
    channel_min_us: 600          # the joints' calibrated range; the factory 992..2000 µs would clamp the gait
    channel_max_us: 2400
    on_error: ignore             # keep the targets on a serial error (the factory "off" goes limp)
