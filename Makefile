# Every target installs what it needs first (`install` is idempotent and quick on a second run).
SHELL := /bin/bash
PY_SYS ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

# make sim: the paper's circle experiment (x² + y² = 4 from (−0.25, 2.0)), the whole circle this time.
SIM_CONTROLLER ?= $(if $(wildcard policies/residual_los.onnx),policy,los)
SIM_ARGS ?= --path circle:r=2 --start=-0.25,2.0,3.1416 --target-distance 12.2 --duration 70
RUN_ROOT ?= runs
PREFIX ?= /opt/snake-controller
DESTDIR ?=
ROBOT ?=
RUN ?= $(RUN_ROOT)/latest
comma := ,

.PHONY: install test test-all sim hil train train-all sweep evaluate robustness bench soak calibrate logs analyze install-service lint clean tensorboard

install: $(STAMP)
	@command -v rsync >/dev/null || (apt-get update -qq && apt-get install -y -qq --no-install-recommends rsync) || echo "warning: rsync not installed; make logs will copy over plain ssh instead"

$(STAMP): pyproject.toml
	@command -v systemd-analyze >/dev/null || (apt-get update -qq && apt-get install -y -qq --no-install-recommends systemd)
	@# librealsense (the realsense extra's pyrealsense2 wheel) loads Debian's libusb-1.0 at import
	@ldconfig -p | grep -q 'libusb-1.0.so.0 ' || (apt-get update -qq && apt-get install -y -qq --no-install-recommends libusb-1.0-0) || echo "warning: libusb-1.0-0 not installed; the realsense tests will be skipped"
	test -x $(PY) || $(PY_SYS) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch first, pinned: an unpinned torch (e.g. via stable-baselines3) pulls a CUDA build of several GB.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[sim,train,dev,realsense]'
	touch $(STAMP)

test: install
	$(PY) -m pytest -q

test-all: install  ## including the slow suites (training, soak)
	$(PY) -m pytest -q -m ''

sim: install
	$(PY) -m sim_harness run --controller $(SIM_CONTROLLER) $(SIM_ARGS) --out $(RUN_ROOT)

# make hil PAN=/dev/ttyUSB0 [JOINTS=/dev/ttyACM0] [HIL_ARGS=...]: the real pan servo (and joint controller) in
# the loop with the simulated robot, real time (docs/operations.md, bring-up).
HIL_ARGS ?= --controller los --path line:y=0.5 --duration 30
HIL_SPEC = $(if $(PAN),pan=$(PAN))$(if $(and $(PAN),$(JOINTS)),$(comma))$(if $(JOINTS),joints=$(JOINTS))
hil: install
	@test -n "$(PAN)$(JOINTS)" || { echo "usage: make hil PAN=/dev/ttyUSB0 [JOINTS=/dev/ttyACM0] [HIL_ARGS='--path ... --duration S']" >&2; exit 2; }
	$(PY) -m sim_harness run --hil "$(HIL_SPEC)" $(HIL_ARGS) --out $(RUN_ROOT)

# make lint: ruff (its version and rule set pinned in pyproject.toml, complexity ≤ 10 and ≤ 10 parameters among
# them), the import contracts (lint-imports: the layers policies → sim_harness → firmware_py, calibration →
# firmware_py; [tool.importlinter]), no function over 50 lines ([tool.function-length]), mypy over firmware_py
# ([tool.mypy]) and ≥ 90 % of firmware_py's functions fully annotated. The allow-lists of the size rules and the
# type checker are in pyproject.toml, each entry with its reason. .pre-commit-config.yaml runs the same.
LINT_PATHS := firmware_py sim_harness policies calibration tests tools
lint: install
	$(PY) -m ruff check $(LINT_PATHS)
	$(VENV)/bin/lint-imports
	$(PY) tools/check_function_length.py
	$(VENV)/bin/mypy
	$(PY) tools/annotation_coverage.py firmware_py --min 0.9

install-service:
	bash systemd/install.sh "$(DESTDIR)" "$(PREFIX)"

clean:
	rm -rf build .pytest_cache

bench: install  ## BENCH_SCALE=K: the loop on a K× slower computer (the loop's ms targets scale with K)
	$(PY) -m policies.bench --out $(or $(BENCH_JSON),build/bench.json) $(if $(BENCH_SCALE),--compute-scale $(BENCH_SCALE))

logs: install  ## copy new runs from the robot (ROBOT=user@host[:/dir]) or a local folder into logs/
	@test -n "$(ROBOT)" || { echo "usage: make logs ROBOT=user@host[:/dir] | ROBOT=/local/dir [LOGS=logs]" >&2; exit 2; }
	$(PY) -m sim_harness.analysis.fetch_logs "$(ROBOT)" --dest "$(or $(LOGS),logs)"

analyze: install  ## report (plots + summary.json) for one run: RUN=runs/latest by default
	$(PY) -m sim_harness.analysis.analyze "$(RUN)" $(if $(OUT),--out "$(OUT)")

# make calibrate: the technician's routine (docs/calibration.md). CAL_IMAGES=DIR or CAMERA=/dev/videoN.
CONFIG ?= firmware_py/configs/robot.yaml
CAL_BOARD ?= chessboard:9x6:0.025
CAL_SHEETS ?= build/marker_sheets
CAL_STEPS ?= intrinsics markers pan-zero servo-trim
calibrate: install
	$(if $(filter intrinsics,$(CAL_STEPS)),@test -n "$(CAL_IMAGES)$(CAMERA)" || { echo "make calibrate: give CAL_IMAGES=DIR or CAMERA=/dev/videoN (or leave intrinsics out of CAL_STEPS)" >&2; exit 2; })
	$(if $(filter intrinsics,$(CAL_STEPS)),$(PY) -m calibration intrinsics $(if $(CAL_IMAGES),--images $(CAL_IMAGES),--camera $(CAMERA)) --board $(CAL_BOARD) --config $(CONFIG))
	$(if $(filter markers,$(CAL_STEPS)),$(PY) -m calibration markers --config $(CONFIG) --out $(CAL_SHEETS))
	$(if $(filter pan-zero,$(CAL_STEPS)),$(PY) -m calibration pan-zero --config $(CONFIG) --write)
	$(if $(filter servo-trim,$(CAL_STEPS)),$(PY) -m calibration servo-trim --config $(CONFIG) --write)

soak: install  ## 10 minutes at real time: deadline misses, tick jitter, memory growth (build/soak.json); SOAK_SCALE=K: a K× slower computer
	$(PY) -m sim_harness.soak --duration $(or $(SOAK_S),600) --compute-scale $(or $(SOAK_SCALE),1) --json $(or $(SOAK_JSON),build/soak.json)

# Training (docs/training.md). `make train`: the shipped hierarchical policy from scratch, exported, evaluated.
SWEEP ?= policies/runs/sweep
SEEDS ?= 1,2,3
train: install
	$(PY) -m policies.train --method hierarchical --timesteps 1000000 --seed 1 --out policies/runs/hierarchical
	$(PY) -m policies.export --run policies/runs/hierarchical --out policies/hierarchical.onnx
	$(MAKE) evaluate

# make sweep: every shipped method × SEEDS on Ray Tune (local, or the cluster at RAY_ADDRESS), the shipped reward and
# observation; then the same under the paper's reward and observation (Figure 2 both ways, end-to-end at 2 M steps),
# and the randomised policy.
PAPER_SETTINGS := --set observation.layout=paper --set sim.start=paper --set reward.r_p_full_speed_m_s=0 \
	--set reward.c_target=0 --set reward.c_p_fine=0 --set sim.episode_max_s=40
# The shipped controller, the residual on LOS, is trained with twice the precision weight (docs/training.md), its
# checkpoint and seed chosen on the suite by issue 28's targets (train-all); under the shipped reward it is Figure
# 2's third method.
sweep: install
	$(PY) -m policies.sweep --methods residual_los --seeds $(SEEDS) --timesteps 1000000 --out $(SWEEP)/residual --set reward.c_p_fine=2
	$(PY) -m policies.sweep --methods hierarchical,hierarchical_no_head_penalty --seeds $(SEEDS) --timesteps 1000000 --out $(SWEEP)/shipped
	$(PY) -m policies.sweep --methods end_to_end --seeds $(SEEDS) --timesteps 2000000 --out $(SWEEP)/shipped
	$(PY) -m policies.sweep --methods residual_los --seeds $(SEEDS) --timesteps 1000000 --out $(SWEEP)/residual_shipped_reward
	$(PY) -m policies.sweep --methods hierarchical --seeds $(SEEDS) --timesteps 1000000 --out $(SWEEP)/randomised --set sim.randomization.enabled=true
	$(PY) -m policies.sweep --methods hierarchical --seeds $(SEEDS) --timesteps 1000000 --out $(SWEEP)/paper $(PAPER_SETTINGS)
	$(PY) -m policies.sweep --methods end_to_end --seeds $(SEEDS) --timesteps 2000000 --out $(SWEEP)/paper $(PAPER_SETTINGS)

train-all: sweep  ## the sweep, the best seed of each method shipped (chosen on the suite), then the report
	$(PY) -m policies.ship --sweep $(SWEEP)/shipped --randomised $(SWEEP)/randomised
	$(PY) -m policies.select --runs $(SWEEP)/residual --method residual_los --newest-first
	$(PY) -m policies.ship --sweep $(SWEEP)/residual --policy-file selected.onnx --by-targets
	$(MAKE) evaluate

# make tensorboard: the training curves of every run under RUNS (policies.train writes tb/ in each run folder;
# each sweep trial is one). Loopback only; TB_PORT=6006. From a laptop: ssh -L 6006:localhost:6006 host.
RUNS ?= policies/runs
TB_PORT ?= 6006
tensorboard: install
	$(VENV)/bin/tensorboard --logdir "$(RUNS)" --host 127.0.0.1 --port $(TB_PORT)

CURVE_RUNS = $(if $(wildcard $(SWEEP)/shipped),--runs $(SWEEP)/shipped) \
	$(if $(wildcard $(SWEEP)/residual_shipped_reward),--runs $(SWEEP)/residual_shipped_reward) \
	$(if $(wildcard $(SWEEP)/residual),--runs "$(SWEEP)/residual=c_p_fine 2") \
	$(if $(wildcard $(SWEEP)/paper),--runs "$(SWEEP)/paper=paper reward") \
	$(if $(wildcard $(SWEEP)/randomised),--runs "$(SWEEP)/randomised=randomised")
evaluate: install  ## learning curves (when the sweep's runs are here), the evaluation suite, the robustness matrix, the report (policies/reports/)
	$(if $(strip $(CURVE_RUNS)),$(PY) -m policies.curves $(CURVE_RUNS),@echo "no runs in $(SWEEP): learning curves kept as committed")
	$(PY) -m policies.evaluate
	$(if $(wildcard $(SWEEP)/residual),$(PY) -m policies.pareto --learned residual_los=$(SWEEP)/residual \
		$(if $(wildcard $(SWEEP)/residual/runs/*/selected.onnx),--learned residual_los+selected=$(SWEEP)/residual@selected.onnx) \
		$(foreach m,hierarchical end_to_end,--learned $(m)=$(SWEEP)/shipped) \
		$(if $(wildcard $(SWEEP)/residual_shipped_reward),--learned residual_los+shipped_reward=$(SWEEP)/residual_shipped_reward) \
		--harness residual_los=policies/residual_los.onnx --harness los=los)
	$(PY) -m policies.robustness $(ROBUSTNESS_ARGS)
	$(PY) -m policies.report

# the shipped controller against the tuned LOS (docs/baselines.md: Δ 0.2 m, k_p 0.3), issue 28's yardstick
ROBUSTNESS_ARGS ?= --controller residual_los --controller los=los:0.2,0.3
robustness: install  ## the suite under each perturbation knob's range edges (docs/robustness.md; ~10-15 min on 2 cores)
	$(PY) -m policies.robustness $(ROBUSTNESS_ARGS)
