import os

# MuJoCo picks its GL backend at first import; software EGL is what this machine and CI have.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from pathlib import Path

# The harness's config sections (`sim`, `harness`) are sim_harness's: importing it adds them to the schema
# (sim_harness/config.py). Tests read harness.yaml through firmware_py.config everywhere, so every test process
# has them, whichever test file runs alone; tests/test_config_sections.py checks the robot without them.
import sim_harness.config  # noqa: F401

# shared/ lies beside the repository (CI copies it there); /work/shared on developers' machines.
_REPO = Path(__file__).resolve().parents[1]
SHARED_DIR = next((p for p in (Path(os.environ.get("SNAKE_SHARED_DIR", "")), _REPO.parent / "shared",
                               Path("/work/shared")) if str(p) and (p / "external").is_dir()), _REPO.parent / "shared")
EXTERNAL_DIR = SHARED_DIR / "external"
