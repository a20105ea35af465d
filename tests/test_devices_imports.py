"""The device layer runs on the robot: it must not pull in simulation or training libraries."""
import subprocess
import sys

FORBIDDEN = ("mujoco", "torch", "gymnasium", "matplotlib", "sim_harness")


def assert_imports_nothing_forbidden(modules: str) -> None:
    """Import `modules` in a fresh interpreter; none of FORBIDDEN may come along."""
    code = (
        f"import sys, {modules}\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r}]\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 0, result.stdout + result.stderr


def test_device_modules_import_no_sim_or_training_library():
    assert_imports_nothing_forbidden("firmware_py.devices, firmware_py.devices.camera_v4l2, "
                                     "firmware_py.devices.dynamixel, firmware_py.devices.maestro")


def test_interfaces_import_without_drivers():
    code = ("import sys, firmware_py.devices\n"
            "sys.exit(1 if {'cv2', 'dynamixel_sdk', 'serial'} & set(sys.modules) else 0)\n")
    assert subprocess.run([sys.executable, "-c", code], timeout=60, check=False).returncode == 0


def test_the_robot_cli_imports_no_sim_or_training_library():
    """`python -m firmware_py` imports its whole command set at the top: still nothing of the simulator's."""
    assert_imports_nothing_forbidden("firmware_py.cli")
