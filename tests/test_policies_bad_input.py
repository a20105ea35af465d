"""policies.train / evaluate / sweep / ship / robustness answer bad input in one line naming the flag or file,
exit code 2: never a traceback or a silent exit 0 (issue 17). The command line itself runs as a real subprocess
once per entry point, with torch, stable-baselines3 and Ray made unimportable: a bad flag is answered before any
of them would load (issue 25). The families of bad flags and files run in-process, through the same entry
points (`_cli`, the one-line wrapper) the command line calls."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# runs `python -m MODULE ARGS...` with the training and sweep libraries blocked
WITHOUT_TORCH = """
import runpy, sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'torch', 'stable_baselines3', 'ray'}:
            raise ImportError('blocked ' + name)
sys.meta_path.insert(0, Block())
sys.argv = sys.argv[1:]
runpy.run_module(sys.argv[0], run_name='__main__', alter_sys=True)
"""


def run_cli(*args: str, without_torch: bool = False) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), "RAY_ADDRESS": ""}
    argv = ["-c", WITHOUT_TORCH, *args] if without_torch else ["-m", *args]
    return subprocess.run([sys.executable, *argv], check=False, capture_output=True, text=True, cwd=REPO,
                          env=env, timeout=120)


def assert_one_line_bad_input(proc: subprocess.CompletedProcess, *names: str) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


def cli_in_process(capsys, cli, argv: list[str]) -> subprocess.CompletedProcess:
    """An entry point called as the command line calls it: its exit code and what it printed."""
    capsys.readouterr()
    try:
        code = cli(argv)
    except SystemExit as exc:  # argparse's answer to a bad flag
        code = exc.code
    out = capsys.readouterr()
    return subprocess.CompletedProcess(argv, code, out.out, out.err)


def _evaluate_cli(argv: list[str]) -> int:
    from policies import evaluate
    from policies.cli_checks import exits_on_input_error

    return exits_on_input_error(lambda: evaluate.main(argv) and 0)()


@pytest.mark.parametrize("argv, names", [
    (["policies.train", "--timesteps", "0"], ["--timesteps"]),
    (["policies.sweep", "--methods", "hierarchical", "--seeds", "1,-2", "--timesteps", "10"], ["--seeds"]),
    (["policies.evaluate", "--controller", "mine=/no/such/policy.onnx"], ["--controller", "/no/such/policy.onnx"]),
])
def test_the_command_lines_answer_a_bad_flag_without_loading_torch(tmp_path, argv, names):
    proc = run_cli(*argv, "--out", str(tmp_path / "out"), without_torch=True)
    assert_one_line_bad_input(proc, *names)
    assert not (tmp_path / "out").exists()


@pytest.fixture
def corrupt_run(tmp_path) -> Path:
    run = tmp_path / "corrupt_run"
    run.mkdir()
    (run / "run.json").write_bytes(b"\x89{not json")
    return run


@pytest.fixture
def bad_onnx(tmp_path) -> Path:
    path = tmp_path / "bad.onnx"
    path.write_bytes(b"\x08\x07garbage, not a protobuf")
    return path


# --------------------------------------------------------------------------------------------- policies.train
@pytest.mark.parametrize("argv, names", [
    (["--timesteps", "0"], ["--timesteps"]),
    (["--timesteps", "-5"], ["--timesteps"]),
    (["--learning-rate", "nan"], ["--learning-rate"]),
    (["--gamma", "1.5"], ["--gamma"]),
    (["--n-envs", "0"], ["--n-envs"]),
    (["--threads", "0"], ["--threads"]),
    (["--checkpoint-every", "0"], ["--checkpoint-every"]),
    (["--set", "reward.no_such_key=1"], ["--set", "reward.no_such_key"]),
    (["--reward", "no_such_key=1"], ["--reward", "no_such_key"]),
    (["--reward", "c_e=abc"], ["--reward", "c_e"]),
])
def test_train_bad_flags(capsys, tmp_path, argv, names):
    from policies import train

    proc = cli_in_process(capsys, train._cli, [*argv, "--out", str(tmp_path / "run")])
    assert_one_line_bad_input(proc, *names)
    assert not (tmp_path / "run").exists()  # refused before anything was written


def test_train_resume_on_a_corrupt_run_json(capsys, corrupt_run):
    from policies import train

    proc = cli_in_process(capsys, train._cli, ["--resume", "--out", str(corrupt_run)])
    assert_one_line_bad_input(proc, str(corrupt_run / "run.json"))


@pytest.mark.parametrize("argv, flag", [
    (["--timesteps", "1e3"], "--timesteps"), (["--seed", "-1"], "--seed"), (["--seed", "4294967296"], "--seed"),
    (["--n-steps", "0"], "--n-steps"), (["--batch-size", "1"], "--batch-size"), (["--n-epochs", "0"], "--n-epochs"),
    (["--learning-rate", "0"], "--learning-rate"), (["--learning-rate", "inf"], "--learning-rate"),
    (["--gamma", "-0.1"], "--gamma"), (["--gamma", "nan"], "--gamma"), (["--gae-lambda", "2"], "--gae-lambda"),
    (["--clip-range", "0"], "--clip-range"), (["--ent-coef", "-1"], "--ent-coef"), (["--vf-coef", "nan"], "--vf-coef"),
    (["--max-grad-norm", "-inf"], "--max-grad-norm"), (["--log-std-init", "nan"], "--log-std-init"),
    (["--n-envs", "1", "--n-steps", "1"], "--n-steps"), (["--threads", "two"], "--threads"),
])
def test_train_every_numeric_flag_has_a_range(capsys, argv, flag):
    from policies import train

    with pytest.raises(SystemExit) as exc:
        train.parse_args(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and flag in err[0], err


def test_train_in_process_bad_input_is_an_input_error(tmp_path):
    """In-process callers get InputError (the command line turns it into the one line): a corrupt checkpoint,
    --out on a file, an unknown --set key, a run.json that is JSON but not a run's."""
    from policies import train
    from policies.cli_checks import InputError

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "step_000000512.zip").write_bytes(b"PK not a zip")
    (run / "checkpoints" / "step_000000512_vecnormalize.pkl").write_bytes(b"not a pickle")
    tiny = ["--vec", "dummy", "--n-envs", "1", "--n-steps", "64", "--batch-size", "64", "--timesteps", "1024"]
    with pytest.raises(InputError, match=r"step_000000512_vecnormalize\.pkl"):
        train.main(["--resume", "--out", str(run), "--no-export", *tiny])
    (tmp_path / "a_file").write_text("")
    with pytest.raises(InputError, match="--out"):
        train.main(["--out", str(tmp_path / "a_file"), *tiny])
    (run / "run.json").write_text('{"reward_overrides": "c_e=1"}')
    with pytest.raises(InputError, match="reward_overrides"):
        train.main(["--resume", "--out", str(run), *tiny])


# ------------------------------------------------------------------------------------------ policies.evaluate
def test_evaluate_missing_policy_file(capsys, tmp_path):
    missing = tmp_path / "missing.onnx"
    proc = cli_in_process(capsys, _evaluate_cli, ["--controller", f"mine={missing}", "--out", str(tmp_path / "ev")])
    assert_one_line_bad_input(proc, "--controller", str(missing))


def test_evaluate_corrupt_policy_file(capsys, tmp_path, bad_onnx):
    proc = cli_in_process(capsys, _evaluate_cli, ["--controller", "los", "--controller", f"mine={bad_onnx}",
                                                  "--suite", "short", "--out", str(tmp_path / "ev")])
    assert_one_line_bad_input(proc, "--controller", str(bad_onnx))
    assert not (tmp_path / "ev").exists()  # LOS did not run first: every controller loads before any run


@pytest.mark.parametrize("spec", ["los:1,nan", "los:-1,0.2", "los:x", "stochastic:{tmp}"])
def test_evaluate_bad_controller_specs(capsys, tmp_path, spec):
    from policies import evaluate
    from policies.cli_checks import InputError

    spec = spec.format(tmp=tmp_path)
    with pytest.raises(InputError, match="--controller"):
        evaluate.main(["--controller", f"x={spec}", "--out", str(tmp_path / "ev"), "--no-plots"])


# --------------------------------------------------------------------------------------------- policies.sweep
@pytest.mark.parametrize("argv, names", [
    (["--seeds", "1", "--timesteps", "0"], ["--timesteps"]),
    (["--seeds", "1,-2", "--timesteps", "10"], ["--seeds"]),
    (["--seeds", "1", "--timesteps", "10", "--set", "reward.no_such_key=1|2"], ["--set", "reward.no_such_key"]),
    (["--seeds", "1", "--timesteps", "10", "--cpus-per-trial", "nan"], ["--cpus-per-trial"]),
])
def test_sweep_bad_flags(capsys, monkeypatch, tmp_path, argv, names):
    from policies import sweep

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    proc = cli_in_process(capsys, sweep._cli, ["--methods", "hierarchical", *argv, "--out", str(tmp_path / "sweep")])
    assert_one_line_bad_input(proc, *names)
    assert not (tmp_path / "sweep").exists()  # no Ray cluster started, nothing written


@pytest.mark.parametrize("argv, flag", [
    (["--methods", "hierarchical", "--seeds", "1,1"], "--seeds"),
    (["--methods", "hierarchical,hierarchical", "--seeds", "1"], "--methods"),
    (["--methods", "hierarchical", "--seeds", "1", "--set", "reward.c_e=abc"], "reward.c_e"),
    (["--methods", "hierarchical", "--seeds", "1", "--set", "reward.c_e=1|1"], "--set"),
    (["--methods", "hierarchical", "--seeds", "1", "--cpus-per-trial", "100000"], "--cpus-per-trial"),
])
def test_sweep_refuses_before_any_trial(monkeypatch, tmp_path, argv, flag):
    from policies import sweep

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setattr(sweep, "run_sweep", lambda *a, **k: pytest.fail("a trial started"))
    with pytest.raises(sweep.SweepError, match=flag):
        sweep.main([*argv, "--timesteps", "10", "--out", str(tmp_path / "sw")])


# ---------------------------------------------------------------------------------- policies.ship, robustness
def test_ship_sweep_that_is_not_a_directory(tmp_path):
    assert_one_line_bad_input(run_cli("policies.ship", "--sweep", str(tmp_path / "none")), "--sweep")


def test_ship_run_json_that_is_not_a_run(tmp_path):
    run = tmp_path / "sweep" / "runs" / "hierarchical_s1"
    run.mkdir(parents=True)
    (run / "episodes.csv").write_text("timesteps,return\n")
    (run / "run.json").write_text("[1, 2]")
    proc = run_cli("policies.ship", "--sweep", str(tmp_path / "sweep"), "--no-copy", "--out", str(tmp_path / "o"))
    assert_one_line_bad_input(proc, str(run / "run.json"))


def test_robustness_corrupt_policy_file(tmp_path, bad_onnx):
    proc = run_cli("policies.robustness", "--controller", f"mine={bad_onnx}", "--suite", "short",
                   "--out", str(tmp_path / "rob"))
    assert_one_line_bad_input(proc, "--controller", str(bad_onnx))


def test_robustness_out_on_a_file(capsys, tmp_path):
    from policies import robustness

    (tmp_path / "a_file").write_text("")
    with pytest.raises(SystemExit) as exc:
        robustness.main(["--controller", "los", "--suite", "short", "--out", str(tmp_path / "a_file")])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and "--out" in err[0], err


# ---------------------------------------------------------------------------------------------- strict JSON
def _strict_load(path: Path):
    """json.loads that refuses NaN/Infinity, as jq and JavaScript do."""
    def refuse(name):
        raise ValueError(f"{path}: non-standard JSON constant {name}")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_a_nan_figure_is_written_as_null(tmp_path):
    """A run whose return is NaN makes the controller's mean NaN: eval_summary.json says null, and stays JSON."""
    from policies.eval_report import summarise, write_outputs

    row = {"controller": "los", "case": "line_1", "kind": "line", "group": "regular", "path": "line:y=0",
           "start": "0 0 0", "converged": True, "convergence_time_s": 3.0, "cross_track_mean_m": 0.05,
           "cross_track_p95_m": 0.08, "cross_track_max_m": 0.1, "head_swing_p95_rad": 0.02, "success": True,
           "time_to_target_s": 20.0, "progress_m": 7.0, "speed_along_path_m_s": 0.3, "duration_s": 21.0,
           "episode_return": math.nan, "p_h_frac": 0.0}
    summary = summarise([row])
    assert math.isnan(summary[0]["episode_return_mean"])
    write_outputs([row], summary, str(tmp_path), {"paired": {"los_s": math.inf}})
    data = _strict_load(tmp_path / "eval_summary.json")
    assert data["summary"][0]["episode_return_mean"] is None and data["paired"]["los_s"] is None
    assert data["summary"][0]["cross_track_mean_m"] == 0.05


def test_policies_write_json_only_through_strict_json():
    """No plain json.dump(s) left in policies/: each would write NaN where a figure is undefined."""
    offenders = []
    for path in sorted((REPO / "policies").glob("*.py")):
        for n, line in enumerate(path.read_text().splitlines(), start=1):
            if ("json.dump(" in line or "json.dumps(" in line) and "strict_json." not in line:
                offenders.append(f"{path.name}:{n}: {line.strip()}")
    assert offenders == []
