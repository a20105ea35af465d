"""N snakes stepped together: the physics of every training environment.

One policy step of N snakes is one call of MuJoCo's threaded `rollout` (one MjData per thread, the GIL
released): the step's joint commands for all N snakes go in as a control array [N, substeps, nu], their
states come out. Everything around it — gait, path tracking, observation, reward, termination — is the
firmware_py code in its vector form, computed for all N at once in numpy. `SnakeEnv` is a batch of one,
`BatchedSnakeEnv` the Gymnasium vector env of N; both therefore give the same trajectory for the same task
and actions.

Each snake may have its own MjModel (`set_model`): rollout takes one model per trajectory, so domain
randomisation gives every snake its own physics. With `perturbable=True` every snake owns a model copy, and
`reset(i, task, knobs)` applies the sim_harness.perturb knobs for its episode: friction, mass and servo limits
in its MjModel, joint zero errors added to its servo targets, and — when a camera knob is given — its
observation built from the modelled estimate the daemon would hold (sim_harness.sensing: latency, frame rate,
noise, the daemon's carry-forward), not from the truth. Reward and termination always use the truth.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from firmware_py.config import Config
from firmware_py.controllers.los import LosBatch
from firmware_py.gait import clip_joint_angles, gait_angles_batch, start_ramp
from firmware_py.localization.board_view import BoardGeometry, BoardView, board_view
from firmware_py.localization.marker_map import load_marker_map
from firmware_py.observation import PREVIEW_M, build_observations, layout
from firmware_py.path_tracker import TrackerBatch
from firmware_py.paths import parse_path
from firmware_py.reward import RewardParams, reward_terms_batch
from sim_harness import model as sim
from sim_harness import perturb
from sim_harness.envs.tasks import Task
from sim_harness.sensing import GaitTicks, SensedHeadPose

CAMERA_KNOBS = ("camera_latency_s", "camera_fps", "pose_noise_m")

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS  # what rollout takes and returns: time, qpos, qvel, act, …
INFO_KEYS = ("d_p_m", "d_e_m", "progress_m", "head_x_m", "head_y_m", "head_yaw_rad", "t_s",
             "board_margin_rad", "board_visible", "r_p", "r_e", "p_h", "r_target", "reward", "is_success",
             "boards_lost")


@dataclass
class StepResult:
    obs: np.ndarray  # [N, obs size] float32
    reward: np.ndarray  # [N]
    terminated: np.ndarray  # [N] bool: target reached or strayed off the path
    truncated: np.ndarray  # [N] bool: out of time
    info: dict[str, np.ndarray]  # INFO_KEYS, arrays [N]


class SnakeBatch:
    def __init__(self, n: int, mode: str, cfg: Config, reward: RewardParams, nthread: int = 0,
                 perturbable: bool = False, seed: int = 0):
        if mode not in ("hierarchical", "end_to_end"):
            raise ValueError(f"mode must be 'hierarchical' or 'end_to_end', got {mode!r}")
        if cfg.sim is None:
            raise ValueError(f"{cfg.source}: the environments need a `sim` section")
        self.n, self.mode, self.cfg, self.reward_params = n, mode, cfg, reward
        self.gait = cfg.gait
        self.layout = layout(cfg.observation.layout)
        self.model = sim.build_model(timestep_s=cfg.rates.physics_step_s, robot=cfg.robot)
        self.models = [self.model] * n
        self.idx = sim.SnakeIndex.of(self.model)
        self.scratch = mujoco.MjData(self.model)  # resets are computed here
        self.datas = [mujoco.MjData(self.model) for _ in range(max(1, nthread))]
        self.runner = rollout.Rollout(nthread=nthread)
        self.tick_s = 1.0 / cfg.rates.tick_hz
        self.substeps = sim.substeps(self.model, self.tick_s)
        self.ticks_per_step = cfg.ticks_per_policy_step
        self.step_s = self.ticks_per_step * self.tick_s
        self.max_steps = round(cfg.sim.episode_max_s / cfg.rates.policy_period_s)
        self.nstate = mujoco.mj_stateSize(self.model, STATE_SPEC)
        nstep = self.ticks_per_step * self.substeps
        self._ctrl = np.zeros((n, nstep, self.model.nu))
        self._states = np.zeros((n, nstep, self.nstate))
        self._sensors = np.zeros((n, nstep, self.model.nsensordata))
        self._tick_offsets_s = self.tick_s * np.arange(self.ticks_per_step)
        self.state = np.zeros((n, self.nstate))
        self.t_s = np.zeros(n)
        self.steps = np.zeros(n, dtype=int)
        self.joint_cmd = np.zeros((n, self.gait.n_joints))
        self.pose = np.zeros((n, 3))
        self.tracker = TrackerBatch(n, cfg.task.join_band_m)
        self._init_boards_and_los(cfg, n)
        self.track = None
        self.tasks: list[Task | None] = [None] * n
        self.perturbable = perturbable
        self.knobs: list[dict] = [{} for _ in range(n)]
        self.zero_error = np.zeros((n, self.gait.n_joints))  # true servo zero − commanded zero, per joint
        self.use_estimate = np.zeros(n, dtype=bool)
        self.estimate = np.zeros((n, 3))  # the head pose the observation is built from
        if perturbable:
            self.models = [copy.copy(self.model) for _ in range(n)]
            self.nominal = perturb.NominalPhysics.of(self.model)
            self.sensing = SensedHeadPose(n, self.tick_s, np.random.default_rng([seed, 0x5E75]))
            self.est_tracker = TrackerBatch(n, cfg.task.join_band_m)
            self._zero_rng = np.random.default_rng([seed, 0x2E50])

    def _init_boards_and_los(self, cfg: Config, n: int) -> None:
        self.boards = BoardGeometry.of(load_marker_map(cfg.localization.marker_map_file))
        self.board_margin_rad = np.zeros(n)
        self.blind_s = np.zeros(n)  # how long no board has been keepable (the daemon stops after fix_stop_after_s)
        # the one LOS law on what each snake's controller would see: the residual layout's φ_LOS feature
        self.los = LosBatch(cfg.controller.los, n) if cfg.controller.los is not None else None
        self.los_offset = np.zeros(n)

    def close(self) -> None:
        self.runner.close()

    # --------------------------------------------------------------------------------------------- reset
    def set_model(self, i: int, model: mujoco.MjModel) -> None:
        """Snake i's own physics (same structure as the nominal model, e.g. other friction or masses)."""
        self.models[i] = model

    def reset(self, i: int, task: Task, knobs: dict | None = None) -> None:
        """Snake i at rest at task.start on task.path_spec, with perturbation knobs for this episode (a
        perturbable batch only; nominal where a knob is absent)."""
        if knobs and not self.perturbable:
            raise ValueError("perturbation knobs need SnakeBatch(..., perturbable=True)")
        if self.perturbable:
            self.knobs[i] = knobs = dict(knobs or {})
            perturb.apply_physics(self.models[i], knobs, self.nominal, self.scratch)
            self.zero_error[i] = perturb.joint_zero_errors_rad(knobs, int(self._zero_rng.integers(2**31)))
            self.use_estimate[i] = any(k in knobs for k in CAMERA_KNOBS)
        x, y, yaw = task.start
        sim.reset(self.models[i], self.scratch, self.idx, x, y, yaw)
        mujoco.mj_getState(self.models[i], self.scratch, self.state[i], STATE_SPEC)
        self.tasks[i] = task
        self.t_s[i], self.steps[i] = 0.0, 0
        self.joint_cmd[i] = 0.0
        self.pose[i] = sim.head_pose(self.scratch, self.idx)
        self.board_margin_rad[i] = self.view(self.pose[i:i + 1]).margin_rad[0]
        self.blind_s[i] = 0.0
        path = parse_path(task.path_spec)
        self.tracker.reset(i, path, self.pose[i, :2], task.target_distance_m)
        self.track = self.tracker.update(self.pose[:, :2])
        if self.perturbable:
            self.sensing.reset(i, self.pose[i], self.knobs[i])  # seeded with one fix: the daemon starts on one
            seeded = np.r_[self.sensing.fix_xy[i], self.sensing.fix_yaw[i]]
            self.estimate[i] = seeded if self.use_estimate[i] else self.pose[i]
            self.est_tracker.reset(i, path, self.estimate[i, :2], task.target_distance_m)
            self.est_track = self.est_tracker.update(self.estimate[:, :2])
        if self.los is not None:
            self.los.reset(np.array([i]))
            self._step_los(np.array([i]))

    # ---------------------------------------------------------------------------------------------- step
    def joint_commands(self, actions: np.ndarray) -> np.ndarray:
        """The step's joint commands [N, ticks, 8]: the gait with each snake's offset φ_o, or its held angles,
        as the daemon sends them (zero-order hold at the servo rate, the start ramp over the first period)."""
        ticks_t = self.t_s[:, None] + self._tick_offsets_s
        if self.mode == "hierarchical":
            return gait_angles_batch(self.gait, ticks_t, actions[:, :1], start_ramp(self.gait, ticks_t))
        q = clip_joint_angles(self.gait, actions)
        return np.broadcast_to(q[:, None, :], (self.n, self.ticks_per_step, q.shape[1]))

    def step(self, actions) -> StepResult:
        actions = np.asarray(actions, dtype=float).reshape(self.n, -1)
        commands = self.joint_commands(actions)
        self._ctrl[:, :, self.idx.joint_act] = np.repeat(commands + self.zero_error[:, None, :], self.substeps, axis=1)
        self.runner.rollout(self.models, self.datas, self.state, self._ctrl, skip_checks=True,
                            nstep=self._ctrl.shape[1], state=self._states, sensordata=self._sensors)
        self.state[:] = self._states[:, -1]
        self.pose = sim.head_poses_from_qpos(self.model, self.idx, self.state[:, 1:1 + self.model.nq])
        head_before, d_e_before = self.joint_cmd[:, 0].copy(), self.track.d_e_m
        self.joint_cmd = commands[:, -1].copy()
        self.t_s += self.step_s
        self.steps += 1
        self.track = track = self.tracker.update(self.pose[:, :2])
        if self.perturbable:
            self._sense(actions)
        if self.los is not None:
            self._step_los(np.arange(self.n))
        reached = self.tracker.reached(self.pose[:, :2], track.d_e_m, self.cfg.task.goal_tolerance_m)
        boards_lost = self._boards_lost()
        terms = reward_terms_batch(self.reward_params, track.d_p_m, d_e_before, track.d_e_m, head_before,
                                   self.joint_cmd[:, 0], self.step_s, reached)
        lost = (np.abs(track.d_p_m) > self.cfg.sim.off_track_m) | boards_lost
        truncated = (self.steps >= self.max_steps) & ~(reached | lost)
        info = self.info()
        info.update(terms)
        info["is_success"] = reached
        info["boards_lost"] = boards_lost
        return StepResult(self.observe(), terms["reward"], reached | lost, truncated, info)

    def _step_los(self, rows: np.ndarray) -> None:
        """φ_LOS of the snakes `rows` for this step, from the path state and head yaw their controller sees
        (sim_harness.rollout.controller_view: the modelled estimate where a camera knob is set)."""
        est = self.use_estimate[rows]
        tr, yaw = self.track, self.pose[:, 2]
        d_p, tangent, head_yaw = tr.d_p_m[rows], tr.tangent_yaw_rad[rows], yaw[rows]
        if est.any():
            et = self.est_track
            d_p = np.where(est, et.d_p_m[rows], d_p)
            tangent = np.where(est, et.tangent_yaw_rad[rows], tangent)
            head_yaw = np.where(est, self.estimate[rows, 2], head_yaw)
        self.los_offset[rows] = self.los.act(rows, self.t_s[rows], d_p, tangent, head_yaw, self.joint_cmd[rows])

    def view(self, pose: np.ndarray) -> BoardView:
        """The boards the camera could keep from head poses [K, 3] (the pan's aim rule, its limit, the
        estimator's range and obliqueness)."""
        est = self.cfg.localization.estimator
        return board_view(self.boards, pose[:, :2], pose[:, 2], self.cfg.pan.limit_rad, est.max_range_m,
                          np.radians(est.max_obliqueness_deg))

    def start_in_view(self, start) -> bool:
        """A board is keepable from this start pose (x, y, yaw): the daemon needs a fix to start following."""
        return bool(self.view(np.asarray(start, dtype=float).reshape(1, 3)).visible[0])

    def _boards_lost(self) -> np.ndarray:
        """[N] bool: no board keepable for longer than localization.fix_stop_after_s (where the daemon stops),
        when sim.boards_in_view is on."""
        self.board_margin_rad = self.view(self.pose).margin_rad
        self.blind_s = np.where(self.board_margin_rad >= 0.0, 0.0, self.blind_s + self.step_s)
        return self.cfg.sim.boards_in_view & (self.blind_s > self.cfg.localization.fix_stop_after_s + 1e-9)

    def _sense(self, actions: np.ndarray) -> None:
        """The daemon's estimate after this step: the sensing model fed the true pose at every tick's end,
        with the gait command held over the tick (the daemon's carry-forward; none for joint-angle actions)."""
        nq, k = self.model.nq, self.ticks_per_step
        q = self._states[:, self.substeps - 1::self.substeps, 1:1 + nq]  # [N, ticks, nq] at each tick's end
        poses = sim.head_poses_from_qpos(self.model, self.idx, q.reshape(-1, nq)).reshape(self.n, k, 3)
        ticks_t = (self.t_s - self.step_s)[:, None] + self._tick_offsets_s  # this step's ticks (t_s is past it)
        gait = None
        for j in range(k):
            if self.mode == "hierarchical":
                off = np.clip(actions[:, 0], -self.gait.offset_limit_rad, self.gait.offset_limit_rad)
                gait = GaitTicks(self.gait.omega_rad_s * ticks_t[:, j], self.gait.amplitude_rad
                                 * start_ramp(self.gait, ticks_t[:, j]), np.full(self.n, self.gait.frequency_hz), off)
            est = self.sensing.step(poses[:, j], gait)
        self.estimate = np.where(self.use_estimate[:, None], est, self.pose)
        self.est_track = self.est_tracker.update(self.estimate[:, :2])

    # ------------------------------------------------------------------------------------------- reading
    def observe(self, layout_name: str | None = None) -> np.ndarray:
        """Every snake's observation in the env's layout, or in `layout_name` (evaluation: the controller's).
        Built from what the robot would know: the truth, or the modelled estimate where camera knobs are set."""
        lay = self.layout if layout_name is None else layout(layout_name)
        tr = self.est_track if self.perturbable else self.track
        yaw = self.estimate[:, 2] if self.perturbable else self.pose[:, 2]
        ahead = None
        if lay.needs_heading:
            ahead = (self.est_tracker if self.perturbable else self.tracker).paths.tangents_ahead(tr.s_m, PREVIEW_M)
        return build_observations(lay.name, tr.d_p_m, tr.d_e_m, self.joint_cmd,
                                  self.cfg.observation.d_e_clip_m, yaw, tr.tangent_yaw_rad, ahead, self.los_offset)

    def info(self) -> dict[str, np.ndarray]:
        tr = self.track
        return {"d_p_m": tr.d_p_m.copy(), "d_e_m": tr.d_e_m.copy(), "progress_m": tr.progress_m.copy(),
                "head_x_m": self.pose[:, 0].copy(), "head_y_m": self.pose[:, 1].copy(),
                "head_yaw_rad": self.pose[:, 2].copy(), "t_s": self.t_s.copy(),
                "board_margin_rad": self.board_margin_rad.copy(), "board_visible": self.board_margin_rad >= 0.0}

    def load_into(self, i: int, data: mujoco.MjData) -> None:
        """Snake i's state into an MjData (for rendering or inspection)."""
        mujoco.mj_setState(self.models[i], data, self.state[i], STATE_SPEC)
        mujoco.mj_forward(self.models[i], data)
