"""The service unit: `systemd-analyze verify` clean (with the real-time drop-in), the settings we rely on,
the sysusers entry, and install.sh into a DESTDIR."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SYSTEMD = Path(__file__).resolve().parents[1] / "systemd"
UNIT = SYSTEMD / "snake-controller.service"
VENV_PY = "/opt/snake-controller/.venv/bin/python"


def _unit() -> dict[str, dict[str, list[str]]]:
    """By hand, not configparser: systemd allows repeated keys."""
    out: dict[str, dict[str, list[str]]] = {}
    section = None
    for line in UNIT.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            section = out.setdefault(line.strip("[]"), {})
            continue
        k, v = line.split("=", 1)
        section.setdefault(k, []).append(v)
    return out


def test_unit_settings():
    s = _unit()["Service"]
    one = {k: v[-1] for k, v in s.items()}
    assert one["Type"] == "notify" and one["NotifyAccess"] == "main" and one["Restart"] == "on-failure"
    assert float(one["WatchdogSec"]) >= 1 and one["User"] == "snake"
    assert set(one["SupplementaryGroups"].split()) >= {"dialout", "video"}
    assert one["StateDirectory"] == "snake-controller" and one["KillSignal"] == "SIGTERM"
    assert one["ExecStart"].split()[:4] == [VENV_PY, "-m", "firmware_py", "run"]
    assert one["RestrictAddressFamilies"] == "AF_UNIX"
    for k in ("NoNewPrivileges", "ProtectHome", "PrivateTmp", "ProtectKernelTunables", "ProtectControlGroups",
              "LockPersonality"):
        assert one[k] == "yes", k
    assert one["ProtectSystem"] == "strict"
    # Any of these would hide or block /dev/ttyUSB*, /dev/rfcomm*, /dev/video*.
    for k in ("PrivateDevices", "DeviceAllow", "DevicePolicy", "ProtectClock", "PrivateUsers"):
        assert k not in s, k


def _runs_before_refused(cycle_s: float, interval_s: float, burst: int, horizon_s: float = 4 * 3600.0) -> int | None:
    """How many times systemd starts a unit that fails `cycle_s` after each start (run time + RestartSec)
    before its start rate limit refuses a start (src/basic/ratelimit.c: a window opens at a start and counts
    the starts in it; once it is older than the interval the next start opens a new one; a start beyond
    `burst` in one window is refused and the unit stays failed); None if none is refused within the horizon."""
    window_start, in_window, starts, t = None, 0, 0, 0.0
    while t <= horizon_s:
        if window_start is None or t - window_start > interval_s:
            window_start, in_window = t, 0
        in_window += 1
        if in_window > burst:
            return starts
        starts += 1
        t += cycle_s
    return None


def test_start_limit_stops_a_crash_loop_whatever_its_cycle():
    """A daemon that faults at the same point of every run must stop being restarted: at once (a bad config),
    after the start-up (2 s straightening, up to 15 s of search), or minutes into following. One fault now
    and then is restarted."""
    unit, service = _unit()["Unit"], _unit()["Service"]
    interval_s, burst = float(unit["StartLimitIntervalSec"][-1]), int(unit["StartLimitBurst"][-1])
    restart_s = float(service["RestartSec"][-1])
    for run_s in (0.5, 10.0, 20.0, 60.0, 180.0):  # 10 s: the old 5 starts in 60 s restarted it for ever
        assert _runs_before_refused(run_s + restart_s, interval_s, burst) == burst, run_s
    assert burst >= 2 and _runs_before_refused(1800.0, interval_s, burst) is None  # one fault per half hour


def _verify_copy(tmp_path: Path, with_dropin: bool) -> Path:
    """verify refuses a unit whose ExecStart binary is missing (it is, off the robot) and --root does not
    apply to that check in systemd 252, so verify a copy whose ExecStart names this interpreter; the rest
    of the unit is byte-identical. A drop-in directory next to the copy is loaded like one in /etc."""
    d = tmp_path / "units"
    (d / "snake-controller.service.d").mkdir(parents=True)
    (d / UNIT.name).write_text(UNIT.read_text().replace(VENV_PY, sys.executable))
    if with_dropin:
        for name in ("realtime", "network"):
            shutil.copy(SYSTEMD / "snake-controller.service.d" / f"{name}.conf.example",
                        d / "snake-controller.service.d" / f"{name}.conf")
    return d / UNIT.name


@pytest.mark.parametrize("with_dropin", [False, True])
def test_systemd_analyze_verify(tmp_path, with_dropin):
    exe = shutil.which("systemd-analyze")
    if exe is None:
        pytest.skip("systemd-analyze not installed (Debian/Ubuntu: apt-get install -y systemd)")
    unit = _verify_copy(tmp_path, with_dropin)
    r = subprocess.run([exe, "verify", "--man=no", "--generators=no", str(unit)], capture_output=True,
                       text=True, timeout=30, check=False)
    # verify exits 0 even for "ignoring" warnings: any line about our files fails the test.
    ours = [ln for ln in (r.stdout + r.stderr).splitlines() if str(unit.parent) in ln or UNIT.name in ln]
    assert r.returncode == 0 and not ours, r.stdout + r.stderr


def test_sysusers_entry(tmp_path):
    exe = shutil.which("systemd-sysusers")
    if exe is None:
        pytest.skip("systemd-sysusers not installed (Debian/Ubuntu: apt-get install -y systemd)")
    root = tmp_path / "root"
    (root / "etc").mkdir(parents=True)
    (root / "etc" / "group").write_text("dialout:x:20:\nvideo:x:44:\n")
    (root / "etc" / "passwd").write_text("root:x:0:0:root:/root:/bin/sh\n")
    r = subprocess.run([exe, f"--root={root}", "--dry-run", str(SYSTEMD / "snake-controller.sysusers")],
                       capture_output=True, text=True, timeout=30, check=False)
    assert r.returncode == 0, r.stderr
    assert "Creating user 'snake'" in r.stdout + r.stderr


def test_install_into_destdir(tmp_path):
    dest = tmp_path / "dest"
    for _ in range(2):  # idempotent
        subprocess.run(["bash", str(SYSTEMD / "install.sh"), str(dest), "/opt/snake"], check=True,
                       capture_output=True, timeout=30)
    unit = (dest / "etc/systemd/system/snake-controller.service").read_text()
    assert "ExecStart=/opt/snake/.venv/bin/python -m firmware_py run" in unit
    assert (dest / "etc/systemd/system/snake-controller.service.d/realtime.conf.example").exists()
    assert (dest / "usr/lib/sysusers.d/snake-controller.conf").exists()
    cfg = dest / "etc/snake-controller/robot.yaml"
    if (SYSTEMD.parent / "firmware_py/configs/robot.yaml").exists():
        assert cfg.exists() and (dest / "etc/snake-controller/robot.yaml.example").exists()
    cfg.parent.mkdir(parents=True, exist_ok=True)
    cfg.write_text("mine: true\n")
    subprocess.run(["bash", str(SYSTEMD / "install.sh"), str(dest), "/opt/snake"], check=True, timeout=30,
                   capture_output=True)
    assert cfg.read_text() == "mine: true\n"  # the operator's config is never overwritten


def _dropin(name: str) -> dict[str, str]:
    lines = (SYSTEMD / "snake-controller.service.d" / f"{name}.conf.example").read_text().splitlines()
    return dict(ln.split("=", 1) for ln in (x.strip() for x in lines) if "=" in ln and not ln.startswith("#"))


def _cpus(text: str) -> set[int]:
    """systemd's CPU list: numbers and ranges (1-3), separated by spaces or commas."""
    out: set[int] = set()
    for part in text.replace(",", " ").split():
        lo, _, hi = part.partition("-")
        out |= set(range(int(lo), int(hi or lo) + 1))
    return out


def test_the_realtime_dropin_gives_the_cores_robot_yaml_uses():
    """The unit's CPUAffinity is the loop's core and the localisation worker's, and nothing of core 0 (the
    kernel's interrupts, the rest of the system); the worker's detector threads fit its cores."""
    from firmware_py.config import load_config

    cfg = load_config(str(SYSTEMD.parent / "firmware_py/configs/robot.yaml"), require_files=False)
    loop, worker = set(cfg.rates.loop_cpus), set(cfg.localization.worker_cpus)
    assert loop and worker and not loop & worker  # the loop's core is its own
    assert _cpus(_dropin("realtime")["CPUAffinity"]) == loop | worker and 0 not in loop | worker
    assert cfg.localization.detector_threads <= len(worker)
    assert _dropin("realtime")["CPUSchedulingResetOnFork"] == "yes"  # the worker's thread is not FIFO
