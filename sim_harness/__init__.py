"""The MuJoCo harness: the simulated robot, the training environments and the device twins.

Importing it registers the Gymnasium ids SnakeHierarchical-v0 and SnakeEndToEnd-v0 and the config's `sim` and
`harness` sections (sim_harness/config.py). Gymnasium is imported lazily so that the twins (which the harness
needs) do not pull it in.
"""
import os

import sim_harness.config  # noqa: F401 - registers the sim and harness sections with firmware_py.config

# Headless by default: MuJoCo picks its GL backend at first import, and this harness renders offscreen.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


def _register() -> None:
    try:
        import gymnasium  # noqa: PLC0415 - optional (sim extra), and lazy: see the docstring
    except ImportError:  # the twins work without the sim extra
        return
    for env_id, mode in (("SnakeHierarchical-v0", "hierarchical"), ("SnakeEndToEnd-v0", "end_to_end")):
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="sim_harness.envs.snake_env:SnakeEnv", kwargs={"mode": mode})


_register()
