# The harness at the robot's camera rate (robot.yaml: 30 fps; harness.yaml renders 10 fps, which keeps `make sim`
# and the tests quick). Used by the compute-scale study (policies/compute_study.py) and the bench's real-time
# section; docs/performance.md.
extends: harness.yaml

devices:
  camera: {fps: 30}
