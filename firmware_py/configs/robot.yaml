# The real robot. One schema for robot and harness (firmware_py/config.py); a harness config differs only in
# device endpoints and in the `sim` and `harness` sections. Units are in the key names; angles in radians.
robot:
  n_joints: 8
  module_length_m: 0.12          # joint to joint; the MuJoCo model is built with it (sim_harness/model.py)
  module_mass_kg: 0.416          # each module's whole mass, wheels (and the head's servo and camera) included
  joint_limit_rad: 1.0           # every command is clipped to ±this (modules collide beyond ~1.2 rad)
  camera_ahead_of_pan_axis_m: 0.03
  camera_height_m: 0.12

gait:                            # eq. 7; values and measurements in docs/sim_model.md
  amplitude_rad: 0.3             # head swings ±2.6 cm sideways: small against the 0.10 m convergence band
  frequency_hz: 0.5
  phase_lag_rad: -1.2            # negative: the body wave runs head→tail, so the robot goes head-first
  offset_limit_rad: 0.4          # |φ_o| ≤ this (turn radius ≈ 0.12 m / φ_o); amplitude + offset ≤ joint limit

rates:
  tick_hz: 50                    # control loop = servo stream rate (the Maestro's 20 ms PWM period)
  policy_period_s: 0.1           # 5 ticks
  physics_step_s: 0.01           # harness and training only (2 steps per tick; docs/sim_model.md)
  tick_spin_ms: 0                # 0: sleep to the deadline; with the real-time drop-in (SCHED_FIFO) the wake-up is prompt
  lock_memory: true                 # mlockall at start-up (the unit sets LimitMEMLOCK=infinity)
  loop_cpus: [3]                 # a 4-core board: the loop on core 3 (the realtime drop-in's CPUAffinity=1 2 3)
  gil_switch_ms: 1.0             # the tick waits ≤ this for the worker's Python to hand the GIL back (docs/performance.md)

localization:
  intrinsics_file: intrinsics_d435i_640x480.yaml
  marker_map_file: markers_arena.yaml
  decimate: 2
  roi_tracking: true
  fix_slow_after_s: 0.5          # no marker fix for this long: gait amplitude scaled down
  fix_stop_after_s: 2.0          # no fix for this long: stop safely rather than steer blind
  slow_amplitude_scale: 0.5
  worker: thread                 # detection and the pose beside the tick (firmware_py/localization/worker.py)
  worker_cpus: [1, 2]            # the worker and the detector's threads: cores 1 and 2 (core 0: interrupts, system)
  detector_threads: 1            # pupil-apriltags' own threads; measured on 2 cores in docs/performance.md
  gyro_filter: kalman            # the camera's gyro in the head estimate between fixes: kalman | complementary | off
  estimator:                     # the pose solver's and pan aim's tuning (firmware_py/localization/estimator.py)
    switch_margin_deg: 15.0      # keep the current marker while the pan reaches it with this to spare
    min_decision_margin: 0.0     # AprilTag decision margin below which a detection is ignored
    corner_sigma_px: 0.1         # assumed corner noise: weighs the priors, scales the reported sigmas
    height_sigma_m: 0.01         # how well camera_height_m is known
    tilt_sigma_deg: 0.5          # how far from level the camera may be (the head rocks while it crawls)
    max_reproj_px: 0.5           # largest RMS corner error of a tag in an accepted pose
    edge_margin_px: 3.0          # tags this close to the frame edge (or one code bit) are not used
    max_obliqueness_deg: 45.0    # aim marker: keep the board while it is seen within this of face-on
    max_range_m: 5.0             # aim marker: boards further than this are not aimed at (0.24 m tag: ~30 px)
    board_drop_after_s: 0.4      # aim marker: a board whose detections give no accepted fix this long is dropped
    handover_appear_s: 0.6       # aim marker: a board handed over to must appear in the image within this
    look_sweep_rad_s: 2.0        # a stale fix: the pan looks around where the boards should be, at this rate
    fix_gate_chi2: 16.3          # a fix further from the prediction (χ² over x, y, yaw) is held back until a second frame agrees

pan:
  limit_rad: 2.4435              # ±140°
  speed_rad_s: 6.0
  acquire_sweep_rad_s: 1.0
  aim: marker                    # look at the board (keeps it in view driving past); "square": the paper's rule

controller:
  kind: policy                   # policy | los | gait
  policy_file: ../../policies/residual_los.onnx   # the residual on LOS (docs/training.md); hierarchical.onnx beside it
  los: {lookahead_m: 0.2, kp: 0.25, kd_s: 0.0, commit_turn_rad: 2.4}  # tuned over the suite (docs/baselines.md);
  #   textbook Δ 1 m, kp 0.2; commit_turn_rad: heading error beyond which LOS keeps turning the way it turns
  gait_offset_rad: 0.0

task:
  path: "line:y=0"
  target_distance_m: 5.0         # arc length from the start's closest point to the target point
  goal_tolerance_m: 0.10
  join_band_m: 0.2               # joined within this of the path; only path followed within it counts (docs/conventions.md)

observation:
  d_e_clip_m: 5.0
  layout: heading_preview        # what the environments train with (the daemon builds what a policy's card names)

reward:                          # eqs. 9-12 (training; recorded in the model card). Why these: docs/training.md
  c_p: 1.0
  d1_m: 0.0                      # no flat top: precision inside the 0.10 m band still pays
  d2_m: 3.0                      # = sim.off_track_m: the pull towards the path reaches every start
  decay_m: 0.5                   # r_p = exp(-|d_p|/0.5): 0.82 at 0.1 m, 0.14 at 1 m, 0.05 at 1.5 m
  c_e: 2.0                       # 0.054 per step at 0.27 m/s: small enough that turning towards the path pays
  c_h: 0.5
  phi_star_rad: 0.15             # the gait alone moves φ¹ by ≤ αωΔt = 0.094 rad per policy step
  r_p_full_speed_m_s: 0.2        # r_p in proportion to speed along the path, full from 0.2 m/s (gait 0.27): none standing still
  c_target: 20.0                 # reaching the target point pays once (≈ 20 steps of r_p); 0 and 0 = the paper's reward
  c_p_fine: 1.0                  # + exp(-|d_p|/0.05): 0.67 at 2 cm, 0.14 at 10 cm (the broad kernel: 0.96, 0.82)
  decay_fine_m: 0.05

startup:
  straighten_time_s: 2.0
  acquire_timeout_s: 15.0

devices:
  # The D435i through librealsense (the `realsense` extra): 1 ms exposure, the longest that keeps the localisation
  # error ≤ 1.5 cm on the swinging head (docs/localization.md, "Exposure and motion blur"); raise the gain, not the
  # exposure, in dim light. Without pyrealsense2: {kind: v4l2, device: /dev/video4, fourcc: YUYV} (auto exposure).
  camera: {kind: realsense, device: "", width: 640, height: 480, fps: 30, timeout_s: 0.5, exposure_ms: 1.0, gain: 64,
           gyro_hz: 200}
  pan: {kind: ax12, port: /dev/ttyUSB0, baud: 1000000, id: 1, zero_ticks: 512, direction: 1, timeout_s: 0.02}
  joints:
    kind: maestro
    port: /dev/rfcomm0           # the wireless serial link to the Mini Maestro 12
    baud: 115200
    timeout_s: 0.1
    crc: true                    # "Enable CRC" set on the board: corrupted frames are rejected, not obeyed
    channels:                    # HS-5585MH: ≈0.079°/µs → 725 µs/rad; trims from `make calibrate`
      - {channel: 0, neutral_us: 1500, us_per_rad: 725.3, direction: 1, min_us: 600, max_us: 2400}
      - {channel: 1, neutral_us: 1500, us_per_rad: 725.3, direction: 1, min_us: 600, max_us: 2400}
      - {channel: 2, neutral_us: 1500, us_per_rad: 725.3, direction: 1, min_us: 600, max_us: 2400}
      - {channel: 3, neutral_us: 1500, us_per_rad: 725.3, direction: 1, min_us: 600, max_us: 2400}
      - {channel: 4, neutral_us: 1500, us_per_rad: 725.3, direction: 1, min_us: 600, max_us: 2400}
      - {channel: 5, neutral_us: 1500, us_per_rad: 725.3, direction: 1, min_us: 600, max_us: 2400}
      - {channel: 6, neutral_us: 1500, us_per_rad: 725.3, direction: 1, min_us: 600, max_us: 2400}
      - {channel: 7, neutral_us: 1500, us_per_rad: 725.3, direction: 1, min_us: 600, max_us: 2400}

logging:
  run_root_dir: /var/lib/snake-controller/runs
  keep_runs: 200
  max_total_mb: 2000             # all runs together, camera frames included
  flush_period_s: 0.5
  live: ""                       # live view at HOST:PORT (":8765" = loopback; docs/operations.md); "" = off
  camera_every_n: 0              # every N-th camera frame to /camera as JPEG; 0 = off (a lost fix's frames: always)
  camera_ring_s: 2.0             # frames held in memory for a lost fix (640×480 at 30 fps: 55 MB); 0 = none
  camera_jpeg_quality: 80

recovery:                        # device and loop faults: what the daemon does, docs/faults.md
  retry_backoff_min_s: 0.1       # a failed device is retried this long after the failure...
  retry_backoff_max_s: 1.0       # ...then at doubling intervals up to this
  pan_fault_after_s: 1.0         # pan axis failing (no reply, bad reply, overload) this long: stop safely
  joint_bus_fault_after_s: 1.5   # joint bus lost (no reply, unplugged) this long: stop safely
  joint_heartbeat_s: 0.2         # Get Errors this often: the only way to notice a dead radio link
  overrun_fault_after_s: 1.0     # every tick over its period this long: stop safely (before WatchdogSec=2)
  frozen_camera_detect: true     # bit-identical consecutive frames count as no new frame
