"""policies.curves: Figure 2 from this round's runs beside an earlier round's curves kept by --earlier."""
import csv
import json

import pytest

from policies import curves
from policies.cli_checks import InputError


def _run(root, method, seed, returns):
    run = root / f"{method}_s{seed}"
    run.mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"method": method, "seed": seed}))
    lines = [f"{(i + 1) * 10_000},{r}" for i, r in enumerate(returns)]
    (run / "episodes.csv").write_text("timesteps,return\n" + "\n".join(lines) + "\n")


def test_an_earlier_rounds_method_is_kept_renamed_beside_this_rounds_runs(tmp_path):
    out = tmp_path / "reports"
    _run(tmp_path / "old", "hierarchical", 1, [1.0, 2.0, 3.0, 4.0])
    curves.main(["--runs", str(tmp_path / "old"), "--out", str(out)])
    _run(tmp_path / "new", "end_to_end", 1, [5.0, 6.0, 7.0, 8.0])
    summary = curves.main(["--runs", str(tmp_path / "new"), "--out", str(out),
                           "--earlier", "hierarchical=hierarchical (round 2)"])
    assert set(summary) == {"end_to_end", "hierarchical (round 2)"}
    assert summary["hierarchical (round 2)"]["final_return"] == pytest.approx(4.0)
    with open(out / "learning_curves.csv") as f:
        methods = {r["method"] for r in csv.DictReader(f)}
    assert methods == {"end_to_end", "hierarchical (round 2)"}
    assert set(json.loads((out / "learning_summary.json").read_text())) == set(summary)
    with pytest.raises(InputError, match=r"--earlier 'ppo=x'.*end_to_end, hierarchical"):
        curves.earlier_curves(str(out), ["ppo=x"])
