"""Servo trims with a scripted technician against the Maestro twin, and the targeted config edits they write."""

import textwrap
from pathlib import Path

import pytest
import yaml

from calibration.__main__ import main
from calibration.config_edit import (
    PAN_ZERO_KEY,
    ConfigEditError,
    channel_key,
    edit_text,
    write_config_values,
)
from calibration.servo_trim import parse_nudge
from firmware_py.config import ConfigError, load_config
from firmware_py.daemon.factory import build_joints
from firmware_py.devices.maestro import MaestroJointBus
from sim_harness.twins import MaestroTwin
from sim_harness.twins.maestro_twin import ROBOT_BOARD

ROOT = Path(__file__).resolve().parents[1]
US_PER_RAD = 725.3
SWING_US = US_PER_RAD * 0.2  # calibration.servo_trim.SWING_RAD


def config_tree(tmp_path: Path) -> Path:
    d = tmp_path / "firmware_py" / "configs"
    d.mkdir(parents=True)
    for name in ("robot.yaml", "intrinsics_d435i_640x480.yaml", "markers_arena.yaml"):
        (d / name).write_text((ROOT / "firmware_py" / "configs" / name).read_text())
    (tmp_path / "policies").mkdir()
    shipped = yaml.safe_load((ROOT / "firmware_py" / "configs" / "robot.yaml").read_text())["controller"]["policy_file"]
    (tmp_path / "policies" / Path(shipped).name).write_bytes(b"")  # the policy robot.yaml names: only its existence is checked
    return d / "robot.yaml"


class Technician:
    """Scripted answers; records what the twin was sending on every channel at each prompt and each pause."""

    def __init__(self, twin: MaestroTwin, answers: list[str]):
        self.twin, self.answers = twin, list(answers)
        self.prompts: list[tuple[str, list[float]]] = []
        self.pauses: list[list[float]] = []
        self.lines: list[str] = []

    def pulses(self) -> list[float]:
        self.twin.sync()
        return [float(v) for v in self.twin.targets_pulse_us()[:8]]

    def ask(self, prompt: str) -> str:
        self.prompts.append((prompt, self.pulses()))
        return self.answers.pop(0)

    def sleep(self, _s: float) -> None:
        self.pauses.append(self.pulses())


@pytest.fixture
def twin():
    shipped = yaml.safe_load((ROOT / "firmware_py" / "configs" / "robot.yaml").read_text())
    t = MaestroTwin(crc_enabled=bool(shipped["devices"]["joints"].get("crc", False)), **ROBOT_BOARD)  # as the board is set up
    yield t
    t.close()


def bus_for(cfg_path: Path, twin: MaestroTwin) -> MaestroJointBus:
    return build_joints(load_config(str(cfg_path)), twin.port_path)


def run(cfg_path, twin, answers, *extra):
    tech = Technician(twin, answers)
    rc = main(["servo-trim", "--config", str(cfg_path), *extra], bus=bus_for(cfg_path, twin), ask=tech.ask,
              say=tech.lines.append, sleep=tech.sleep)
    return rc, tech


def test_guided_trim_writes_neutral_and_direction(tmp_path, twin):
    cfg_path = config_tree(tmp_path)
    before = cfg_path.read_text()
    answers = [
        "",  # Enter to start
        "y", "+", "++", "",  # joint 1: right way; 3 × 5 µs to the left -> 1515
        "n", "-", "",  # joint 2: turned right first -> direction −1; '-' (right) is now a longer pulse -> 1505
        "r", "y", "+20", "x", "",  # joint 3: repeat the swing, then +20 µs; a typo is refused -> 1520
        "s",  # joint 4: skipped
        "y", "", "y", "", "y", "", "y", "",  # joints 5-8 fine as they are
    ]
    rc, tech = run(cfg_path, twin, answers, "--write")
    out = "\n".join(tech.lines)
    assert rc == 0, out
    assert not tech.answers

    # The swings of joint 1: +, 0, −, 0 twice around 1500 µs (quarter-µs on the wire), the others held at 1500.
    swing = list(tech.pauses[:8])
    expected_j1 = [1500 + SWING_US, 1500, 1500 - SWING_US, 1500] * 2
    assert [round(p[0] * 4) for p in swing] == [round(v * 4) for v in expected_j1]
    assert all(p[1:] == [1500.0] * 7 for p in swing)
    # Each nudge is on the wire before the next prompt: joint 1 at 1500, 1505, 1515 when asked.
    nudge_prompts = [(p, s) for p, s in tech.prompts if p.startswith("Joint 1 at")]
    assert [s[0] for _, s in nudge_prompts] == [1500.0, 1505.0, 1515.0]
    # Joint 2 swings with joint 1 already at its new neutral.
    j2 = tech.pauses[8:16]
    assert all(p[0] == 1515.0 for p in j2) and max(p[1] for p in j2) == pytest.approx(1500 + SWING_US, abs=0.25)
    # Joint 2's direction was flipped: '-' (turn right) lengthened its pulse.
    assert [s[1] for p, s in tech.prompts if p.startswith("Joint 2 at")] == [1500.0, 1505.0]
    assert "type '+' or '-'" in out  # the typo got the help line
    # Finally every joint sits at its (new) neutral.
    assert tech.pulses() == [1515.0, 1505.0, 1520.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0]

    cfg = load_config(str(cfg_path))
    ch = cfg.devices.joints.channels
    assert [c.neutral_us for c in ch] == [1515, 1505, 1520, 1500, 1500, 1500, 1500, 1500]
    assert [c.direction for c in ch] == [1, -1, 1, 1, 1, 1, 1, 1]
    after = cfg_path.read_text()
    diff = [(a, b) for a, b in zip(before.splitlines(), after.splitlines()) if a != b]
    assert len(diff) == 3 and len(before.splitlines()) == len(after.splitlines())
    assert diff[1] == ("      - {channel: 1, neutral_us: 1500, us_per_rad: 725.3, direction: 1, min_us: 600, max_us: 2400}",
                       "      - {channel: 1, neutral_us: 1505, us_per_rad: 725.3, direction: -1, min_us: 600, max_us: 2400}")
    assert "# HS-5585MH" in after and "wrote devices.joints.channels[0].neutral_us: 1500 -> 1515" in out


def test_dry_run_writes_nothing(tmp_path, twin):
    cfg_path = config_tree(tmp_path)
    before = cfg_path.read_text()
    rc, tech = run(cfg_path, twin, ["y", "+", ""], "--yes", "--joints", "2")
    assert rc == 0
    assert cfg_path.read_text() == before
    assert any("dry run: devices.joints.channels[1].neutral_us = 1505" in line for line in tech.lines)
    assert tech.pulses()[1] == 1505.0  # joint 2 only; the others untouched at neutral
    assert all(p[0] == 1500.0 for p in tech.pauses)


def test_quit_writes_nothing(tmp_path, twin, capsys):
    cfg_path = config_tree(tmp_path)
    before = cfg_path.read_text()
    rc, _ = run(cfg_path, twin, ["y", "+", "q"], "--yes", "--write")
    assert rc == 3 and "nothing written" in capsys.readouterr().err
    assert cfg_path.read_text() == before


def test_trim_limit_and_range(tmp_path, twin):
    cfg_path = config_tree(tmp_path)
    rc, tech = run(cfg_path, twin, ["y", "+150", "+", "-", ""], "--yes", "--joints", "1")
    assert rc == 0
    assert any("re-seat the servo horn" in line for line in tech.lines)  # 1655 µs is > 150 µs off 1500
    assert tech.pulses()[0] == 1645.0


def test_parse_nudge():
    assert parse_nudge("+", 5) == 5 and parse_nudge("---", 5) == -15 and parse_nudge("+-+", 5) == 5
    assert parse_nudge("+20", 5) == 20 and parse_nudge("-7.5", 5) == -7.5
    for bad in ("", "y", "20", "+x", "++2"):
        assert parse_nudge(bad, 5) is None


# ---------------------------------------------------------------------------------------- config edits
BLOCK = textwrap.dedent("""\
    # comment on top
    devices:
      pan:
        zero_ticks: 512     # keep me
        direction: 1
      joints:
        channels:
          - channel: 0
            neutral_us: 1500.0   # trims from make calibrate
            direction: 1
          - {channel: 1, neutral_us: 1500, direction: 1}
    other: &a 7
    alias: *a
    quoted: '12'
""")


def test_edit_text_keeps_comments_and_layout():
    out = edit_text(BLOCK, {PAN_ZERO_KEY: 524, channel_key(0, "neutral_us"): 1512.5, channel_key(1, "direction"): -1})
    assert out == (BLOCK.replace("zero_ticks: 512 ", "zero_ticks: 524 ")
                   .replace("neutral_us: 1500.0   #", "neutral_us: 1512.5   #")
                   .replace("{channel: 1, neutral_us: 1500, direction: 1}", "{channel: 1, neutral_us: 1500, direction: -1}"))


@pytest.mark.parametrize("key,needle", [
    (("devices", "pan", "nope"), "missing"),
    (("devices", "joints", "channels", 5, "direction"), "no such list item"),
    (("quoted",), "plain number"),
    (("devices", "pan"), "plain number"),
    (("other",), "plain number"),  # an anchor: its alias would change as well
    (("alias",), "plain number"),
])
def test_edit_text_refuses(key, needle):
    with pytest.raises(ConfigEditError, match=needle):
        edit_text(BLOCK, {key: 1})


def test_write_config_values_validates_and_keeps_the_file(tmp_path):
    cfg_path = config_tree(tmp_path)
    before = cfg_path.read_text()
    with pytest.raises(ConfigError, match="neutral_us") as e:  # outside min_us..max_us
        write_config_values(str(cfg_path), {channel_key(2, "neutral_us"): 2450})
    assert str(cfg_path) in str(e.value) and ".tmp" not in str(e.value)
    assert cfg_path.read_text() == before
    assert sorted(p.name for p in cfg_path.parent.iterdir()) == ["intrinsics_d435i_640x480.yaml",
                                                                 "markers_arena.yaml", "robot.yaml"]
    report = write_config_values(str(cfg_path), {PAN_ZERO_KEY: 520})
    assert report == [("devices.pan.zero_ticks", 512, 520)]
    assert load_config(str(cfg_path)).devices.pan.zero_ticks == 520
