"""tools/check_function_length.py, the `make lint` rule "no function over 50 lines"."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("check_function_length", REPO / "tools/check_function_length.py")
cfl = importlib.util.module_from_spec(_spec)
sys.modules["check_function_length"] = cfl  # its dataclasses look their module up
_spec.loader.exec_module(cfl)


def source_with(tmp_path: Path, body_lines: int) -> Path:
    """A module with a method `Tool.run` of `body_lines` + 1 lines (its def and body) holding a nested helper."""
    body = "\n".join(f"        x{i} = {i}" for i in range(body_lines - 2))
    path = tmp_path / "tool.py"
    path.write_text(f"class Tool:\n    @staticmethod\n    def run():\n        def helper():\n            return 1\n{body}\n")
    return path


def test_a_function_over_the_limit_is_named_with_its_line_and_length(tmp_path):
    path = source_with(tmp_path, 50)  # def + 50 lines = 51
    (line,) = cfl.problems(cfl.Limits(50, (), {}), [path])
    assert line == f"{path}:3: Tool.run is 51 lines (limit 50)"  # decorators do not count, the def line does
    assert cfl.problems(cfl.Limits(51, (), {}), [path]) == []


def test_the_allow_list_excuses_a_named_function_and_reports_an_entry_no_longer_needed(tmp_path):
    path = source_with(tmp_path, 50)
    allowed = {f"{path}::Tool.run": "in flight"}
    assert cfl.problems(cfl.Limits(50, (), allowed), [path]) == []
    (stale,) = cfl.problems(cfl.Limits(60, (), allowed), [path])
    assert f"{path}::Tool.run is within the limit or gone" in stale


def test_the_command_says_bad_paths_in_one_line_and_passes_on_the_repository():
    run = [sys.executable, str(REPO / "tools/check_function_length.py")]
    bad = subprocess.run([*run, "no/such/dir"], capture_output=True, text=True, cwd=REPO, check=False)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "check_function_length: error: no/such/dir: no such file or folder"]
    ok = subprocess.run(run, capture_output=True, text=True, cwd=REPO, check=False)
    assert ok.returncode == 0, ok.stdout
