"""Timing of every stage of the loop and of the simulator, each against its baseline in this process
(the sections of `make bench`, whose driver, with the training figure and the targets, is policies/bench.py).

- harness run: the unchanged daemon in the lock-step harness on the paper's circle (LOS, 60 s simulated,
  3000 ticks); a whole tick's compute (frame to bytes sent, detection beside it on the worker), p50/p99/max,
  against the 20 ms budget, and against the same run with detection inline in the tick (the baseline, as the
  loop was before issue 24);
- localisation: the run's frames replayed (sim_harness.localization_vs_baseline): ours per frame against
  pupil-apriltags with its defaults on the full frame, timed frame by frame in the same process, with the
  corner and pose agreement; and the lock-step worker's cost model (sim_harness/compute_costs.py) against the
  same frames' measured compute; and the detector's own threads (localization.detector_threads 1 against 2,
  the same frames in turn, tracked and searched whole);
- real time: the daemon at real time at 30 fps, its worker thread beside the tick, against the same with
  detection inline, interleaved: tick compute, deadline misses, pose age (the GIL's effect on the tick);
- localisation on noisy synthetic frames (σ = 2 grey levels, where a full-frame threshold is slow);
- policy inference (onnxruntime, our session against a default one) and the rest of the tick: the gait,
  the servo frame's encoding, and send_angles (encoding + write into the Maestro twin);
- simulator: environment steps/s against raw mj_step of the same motion, interleaved repeats;
- the batched training env against raw mujoco.rollout, nominal and domain-randomised.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time

import gymnasium as gym
import mujoco
import numpy as np
import onnxruntime as ort

from firmware_py.config import load_config, with_changes
from firmware_py.controllers.base import ControlOutput
from firmware_py.controllers.onnx_policy import OnnxPolicy
from firmware_py.daemon.factory import build_joints, build_localizer
from firmware_py.devices.base import Frame
from firmware_py.localization.detection_timing import bench_detection
from firmware_py.observation import LAYOUTS
from sim_harness import model as sim
from sim_harness.compute_costs import CostModel
from sim_harness.envs.vector_env import BatchedSnakeEnv
from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides
from sim_harness.localization_vs_baseline import LocalizerCalls, record_run, replay
from sim_harness.twins import MaestroTwin

HERE = os.path.dirname(os.path.abspath(__file__))
CONFIG_30FPS = os.path.join(HERE, "configs", "harness_30fps.yaml")


def _pcts(xs_ms, prefix: str) -> dict:
    ms = np.asarray(xs_ms, dtype=float)
    return {f"{prefix}_p50_ms": float(np.percentile(ms, 50)), f"{prefix}_p99_ms": float(np.percentile(ms, 99)),
            f"{prefix}_max_ms": float(np.max(ms))}


def _tick_figures(run, prefix: str) -> dict:
    ct, stats = run.daemon.stats.compute, run.daemon.stats
    return {f"{prefix}_count": int(ct.n), f"{prefix}_p50_ms": ct.percentile(50), f"{prefix}_p99_ms": ct.percentile(99),
            f"{prefix}_max_ms": ct.max_ms, f"{prefix}_deadline_misses": int(stats.deadline_misses),
            f"{prefix}_pose_age_p50_ms": stats.pose_age.percentile(50)}


def circle_run(duration_s: float, compute_scale: float = 1.0, worker: str = "thread", realtime: bool = False,
               config: str = DEFAULT_CONFIG):
    """The paper's circle with LOS (a target never reached), nothing written; `worker`: localization.worker."""
    cfg = with_overrides(load_config(config), controller="los", path="circle:r=2", start=[-0.25, 2.0, math.pi],
                         duration=duration_s, target_distance=1e5, compute_scale=compute_scale)
    cfg = with_changes(cfg, {"localization.worker": worker}, "the bench")
    with tempfile.TemporaryDirectory() as tmp:
        return Harness(cfg, config, tmp, record=False, realtime=realtime).run()


def bench_harness_and_localisation(duration_s: float = 60.0, compute_scale: float = 1.0) -> dict:
    """The lock-step run with the worker (its frames recorded), the same run inline (the tick as it was),
    the replay of the frames, and the cost model against them."""
    run, calls = record_run(duration_s, compute_scale=compute_scale)
    out = _tick_figures(run, "tick")
    out["tick_p99_vs_budget"] = out["tick_p99_ms"] / (1e3 / run.cfg.rates.tick_hz)
    inline = _tick_figures(circle_run(duration_s / 2, compute_scale, worker="inline"), "tick_inline")
    out.update(inline)
    out["tick_p99_vs_inline"] = out["tick_p99_ms"] / inline["tick_inline_p99_ms"]
    out.update(replay(run.cfg, calls, compute_scale))
    out.update(cost_model_check(run.cfg, calls))
    out.update(detector_threads_check(run.cfg, calls))
    return out


def _locate_in_turn(locs: dict, calls: LocalizerCalls) -> dict[int, list[float]]:
    """Every recorded frame located by each localiser in `locs` (by detector thread count), one after the other
    on the same frame, the order alternating: wall ms per frame and localiser."""
    wall: dict[int, list[float]] = {nt: [] for nt in locs}
    for n, (_, image, pan, stamp, followed_id, prior) in enumerate(calls.calls):
        frame = Frame(image=image, stamp_s=stamp, frame_id=n)
        for nt in (list(locs) if n % 2 == 0 else list(locs)[::-1]):
            t0 = time.perf_counter()
            locs[nt].take(locs[nt].locate(frame, pan, followed_id, prior=prior))
            wall[nt].append((time.perf_counter() - t0) * 1e3)
    return wall


def detector_threads_check(cfg, calls: LocalizerCalls, threads: tuple[int, ...] = (1, 2)) -> dict:
    """pupil-apriltags' own threads (localization.detector_threads) on this machine's cores: the run's frames
    located by one localiser per thread count, in turn on each frame (same process, same load; wall time, which
    is what the threads could shorten), tracked as in the run and then the same frames searched whole."""
    locs = {nt: build_localizer(with_changes(cfg, {"localization.detector_threads": nt}, "the bench"))
            for nt in threads}
    try:
        for loc in locs.values():
            loc.warm_up()
        tracked = _locate_in_turn(locs, calls)
        for loc in locs.values():  # the same frames searched whole: where the detector's threads could pay
            loc.roi_tracking = False
            loc.estimator.reset()
        whole = _locate_in_turn(locs, calls)
    finally:
        for loc in locs.values():
            loc.close()
    out = {}
    for nt in threads:
        out[f"loc_threads{nt}_p50_ms"] = float(np.median(tracked[nt]))
        out[f"loc_full_scan_threads{nt}_p50_ms"] = float(np.median(whole[nt]))
    for nt in threads[1:]:
        out[f"loc_threads{nt}_vs_1_p50"] = out[f"loc_threads{nt}_p50_ms"] / out["loc_threads1_p50_ms"]
        out[f"loc_full_scan_threads{nt}_vs_1_p50"] = (out[f"loc_full_scan_threads{nt}_p50_ms"]
                                                      / out["loc_full_scan_threads1_p50_ms"])
    return out


def measured_costs(cfg, calls: LocalizerCalls, passes: int = 3) -> tuple[list, np.ndarray]:
    """Each recorded frame located `passes` times by a fresh localiser (the same inputs, so the same work),
    plus each frame searched whole at the configured decimation: (results of the first pass and the full-frame
    searches, (N, 2) least detection and pose ms of each row over the passes)."""
    times, located = [], []
    for _ in range(passes):
        loc = build_localizer(cfg)
        loc.warm_up()
        these = []
        for n, (_, image, pan, stamp, followed_id, _prior) in enumerate(calls.calls):
            these.append(loc.take(loc.locate(Frame(image=image, stamp_s=stamp, frame_id=n), pan, followed_id)))
        loc.roi_tracking = False  # the same frames searched whole (the cost of a full scan, which tracking avoids)
        loc.estimator.reset()
        for n, (_, image, pan, stamp, followed_id, _prior) in enumerate(calls.calls):
            these.append(loc.locate(Frame(image=image, stamp_s=stamp, frame_id=n), pan, followed_id))
        loc.close()
        rows = [(r.detect_s * 1e3, r.pose_s * 1e3) for r in these]
        times.append(rows)
        located = these
    return located, np.min(np.array(times), axis=0)


def fit_costs(cfg, calls: LocalizerCalls, passes: int = 3) -> tuple[CostModel, list, np.ndarray]:
    """The cost model fitted to the recorded frames (measured_costs); (model, results, measured ms)."""
    located, ms = measured_costs(cfg, calls, passes)
    feats = [CostModel.features(r) for r in located]
    det_x, pose_x = np.array([f[0] for f in feats]), np.array([f[1] for f in feats])
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    note = (f"{len(calls.calls)} frames of the lock-step circle run, tracked and searched whole, least of "
            f"{passes} passes; {os.cpu_count()} cores, load average {load:.1f}, {time.strftime('%Y-%m-%d')}")
    return CostModel.fit(det_x, ms[:, 0], pose_x, ms[:, 1], note), located, ms


def cost_model_check(cfg, calls: LocalizerCalls) -> dict:
    """The stored cost model against this run's frames measured now (one pass): how far the model is from this
    machine today (its ratio) and how well it follows frame to frame (its median relative error)."""
    model = CostModel.load()
    located, ms = measured_costs(cfg, calls, passes=1)
    measured = ms.sum(axis=1)
    modelled = np.array([model.seconds(r) * 1e3 for r in located])
    n = len(calls.calls)  # the first n rows are the tracked frames, the rest the full scans
    return {"cost_model_vs_measured_p50": float(np.median(modelled[:n]) / np.median(measured[:n])),
            "cost_model_full_scan_vs_measured_p50": float(np.median(modelled[n:]) / np.median(measured[n:])),
            "cost_model_rel_err_p50": float(np.median(np.abs(modelled - measured) / measured))}


def bench_realtime(duration_s: float = 20.0, repeats: int = 1) -> dict:
    """The daemon at real time at 30 fps: its worker thread beside the tick against detection inline, run after
    run in this process (interleaved `repeats` times); the worst of each kind's runs is reported."""
    worst: dict[str, dict] = {}
    for _ in range(repeats):
        for worker, prefix in (("thread", "rt_tick"), ("inline", "rt_tick_inline")):
            figures = _tick_figures(circle_run(duration_s, worker=worker, realtime=True, config=CONFIG_30FPS), prefix)
            old = worst.get(prefix)
            if old is None or figures[f"{prefix}_p99_ms"] > old[f"{prefix}_p99_ms"]:
                worst[prefix] = figures
    out = {k: v for figures in worst.values() for k, v in figures.items()}
    out["rt_tick_p99_vs_inline"] = out["rt_tick_p99_ms"] / out["rt_tick_inline_p99_ms"]
    return out


def bench_synthetic_detection() -> dict:
    out = {f"synthetic_{k}": v for k, v in bench_detection().items()}
    out["synthetic_detect_roi_vs_full_speedup"] = out["synthetic_detect_full_p50_ms"] / out["synthetic_detect_roi_p50_ms"]
    return out


def bench_policy(n: int = 3000) -> dict:
    """onnxruntime inference of the shipped policy: our session (one thread) against the default session."""
    path = os.path.join(HERE, "..", "policies", "hierarchical.onnx")
    ours = OnnxPolicy(path)
    default = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    size = LAYOUTS[ours.obs_layout].size  # the shipped policy's observation layout
    obs = np.random.default_rng(0).normal(size=(n, size)).astype(np.float32)
    times = {"ours": [], "default": []}
    for i in range(n):
        t0 = time.perf_counter()
        ours.infer(obs[i])
        times["ours"].append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        default.run(["action"], {"obs": obs[i:i + 1]})
        times["default"].append((time.perf_counter() - t0) * 1e3)
    out = {**_pcts(times["ours"], "policy_infer"), **_pcts(times["default"], "policy_infer_default_session")}
    out["policy_infer_default_vs_ours_p50"] = out["policy_infer_default_session_p50_ms"] / out["policy_infer_p50_ms"]
    return out


def bench_tick_rest(n: int = 3000) -> dict:
    """The rest of a tick: the gait for this instant, the Set Multiple Targets frame alone (pulses, encoding),
    and the real Maestro driver's send_angles as the loop calls it (the same encoding, then the write into
    the wire-level twin): joint_send includes servo_frame_encode."""
    cfg = load_config(os.path.join(HERE, "configs", "harness.yaml"))
    out_cmd = ControlOutput(gait_offset_rad=0.1)
    gait, encode, send = [], [], []
    with MaestroTwin(crc_enabled=cfg.devices.joints.crc) as twin:  # the board set up as the config says
        bus = build_joints(cfg, twin.port_path)
        bus.open()
        for i in range(n):
            t0 = time.perf_counter()
            q = out_cmd.joint_command(cfg.gait, i * 0.02)
            t1 = time.perf_counter()
            bus.targets_frame(q)
            t2 = time.perf_counter()
            bus.send_angles(q)  # what the loop calls: encodes again and writes
            t3 = time.perf_counter()
            gait.append((t1 - t0) * 1e3)
            encode.append((t2 - t1) * 1e3)
            send.append((t3 - t2) * 1e3)
            twin.sync()  # one frame per tick on the robot: let the twin drain it (not timed)
        bus.close()
    return {**_pcts(gait, "gait"), **_pcts(encode, "servo_frame_encode"), **_pcts(send, "joint_send")}


def bench_simulator(seconds_sim: float = 30.0, repeats: int = 3) -> dict:
    """Environment steps against raw mj_step over the same simulated motion (the joint commands of every
    tick replayed), interleaved `repeats` times; the median ratio is reported (single runs vary ±10 % here)."""
    env = gym.make("SnakeHierarchical-v0").unwrapped
    steps = int(seconds_sim / env.cfg.rates.policy_period_s)
    model = sim.build_model(timestep_s=env.cfg.rates.physics_step_s, robot=env.cfg.robot)
    data = mujoco.MjData(model)
    idx = sim.SnakeIndex.of(model)
    actions = np.random.default_rng(0).uniform(-0.1, 0.1, size=(steps, 1)).astype(np.float32)
    ratios, env_sps = [], []
    for rep in range(repeats):
        env.reset(seed=rep, options={"path": "line:y=0.5", "target_distance_m": 1e3})
        ctrl_log = []
        t0 = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            ctrl_log.append(env.joint_cmd.copy())
            if term or trunc:
                env.reset(seed=100 + rep, options={"path": "line:y=0.5", "target_distance_m": 1e3})
        env_s = time.perf_counter() - t0
        sim.reset(model, data, idx)
        ticks = np.repeat(np.array(ctrl_log), env.batch.ticks_per_step, axis=0)
        t0 = time.perf_counter()
        for q in ticks:
            data.ctrl[idx.joint_act] = q
            mujoco.mj_step(model, data, nstep=env.batch.substeps)
        raw_s = time.perf_counter() - t0
        ratios.append(raw_s / env_s)
        env_sps.append(steps / env_s)
    sps = float(np.median(env_sps))
    return {"sim_env_steps_per_s": sps, "sim_env_vs_raw_ratio": float(np.median(ratios)),
            "sim_env_vs_raw_ratio_min": float(np.min(ratios)), "sim_realtime_factor": sps * env.cfg.rates.policy_period_s}


def bench_batched_env(steps: int = 400, repeats: int = 3, n: int = 16) -> dict:
    """BatchedSnakeEnv (n snakes, the machine's cores as rollout threads) against raw mujoco.rollout of the
    same controls from the same states, on the same thread pool, interleaved `repeats` times (median ratio).
    The env's rollout call itself is part of its time: the ratio is what everything else costs."""
    env = BatchedSnakeEnv(n, "hierarchical")
    b = env.batch
    actions = np.random.default_rng(0).uniform(-0.4, 0.4, size=(steps, n, 1))
    ratios, env_sps, raw_sps = [], [], []
    for rep in range(repeats):
        env.reset(seed=rep)
        states0, ctrls = [], []
        t0 = time.perf_counter()
        for a in actions:
            states0.append(b.state.copy())
            env.step(a)
            ctrls.append(b._ctrl.copy())
        env_s = time.perf_counter() - t0
        out_state, out_sensor = np.empty_like(b._states), np.empty_like(b._sensors)
        t0 = time.perf_counter()
        for s0, c in zip(states0, ctrls):
            b.runner.rollout(b.models, b.datas, s0, c, skip_checks=True, nstep=c.shape[1], state=out_state,
                             sensordata=out_sensor)
        raw_s = time.perf_counter() - t0
        ratios.append(raw_s / env_s)
        env_sps.append(steps * n / env_s)
        raw_sps.append(steps * n / raw_s)
    env.close()
    return {"batched_env_vs_raw_ratio": float(np.median(ratios)), "batched_env_vs_raw_ratio_min": float(min(ratios)),
            "batched_env_steps_per_s": float(np.median(env_sps)), "raw_rollout_steps_per_s": float(np.median(raw_sps)),
            "batched_env_snakes": n, "batched_env_threads": len(b.datas)}


def bench_randomised_env(steps: int = 300, repeats: int = 3, n: int = 16) -> dict:
    """The batched env with domain randomisation (per-snake physics, zero errors, the modelled camera estimate)
    against the same env without, interleaved in one process (issue 15: training speed within ±20 %)."""
    envs = {"nominal": BatchedSnakeEnv(n, "hierarchical"), "randomised": BatchedSnakeEnv(n, "hierarchical",
                                                                                         randomize=True)}
    actions = np.random.default_rng(0).uniform(-0.4, 0.4, size=(steps, n, 1))
    times = {k: [] for k in envs}
    for rep in range(repeats):
        for name, env in envs.items():
            env.reset(seed=rep)
            t0 = time.perf_counter()
            for a in actions:
                env.step(a)
            times[name].append(time.perf_counter() - t0)
    for env in envs.values():
        env.close()
    nominal, randomised = float(np.median(times["nominal"])), float(np.median(times["randomised"]))
    return {"randomised_env_steps_per_s": steps * n / randomised, "randomised_vs_nominal_env_speed": nominal / randomised}


def main(argv=None) -> int:
    """`python -m sim_harness.stage_timing costs [--write]`: the lock-step worker's cost model measured."""
    p = argparse.ArgumentParser(prog="python -m sim_harness.stage_timing", description=main.__doc__)
    p.add_argument("what", choices=["costs"], help="costs: fit the cost model to a harness run's frames")
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds of the run whose frames are used")
    p.add_argument("--passes", type=int, default=3, help="each frame's time: the least of this many passes")
    p.add_argument("--write", action="store_true", help="store it (sim_harness/configs/compute_costs.json)")
    args = p.parse_args(argv)
    run, calls = record_run(args.duration)
    model, located, ms = fit_costs(run.cfg, calls, args.passes)
    modelled = np.array([model.seconds(r) * 1e3 for r in located])
    measured = ms.sum(axis=1)
    print(model)
    print(f"frames {len(located)}: measured p50 {np.median(measured):.3f} ms, modelled p50 {np.median(modelled):.3f} ms, "
          f"relative error p50 {np.median(np.abs(modelled - measured) / measured):.2f}")
    if args.write:
        model.save()
        print("written sim_harness/configs/compute_costs.json", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
