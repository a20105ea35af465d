"""Perturbation knobs (sim_harness/perturb.py): parsing, config ranges, and that each physics knob really
changes the MuJoCo physics (real mj_step runs of the gait)."""
import copy

import mujoco
import numpy as np
import pytest

from firmware_py.config import ConfigError, load_config, load_config_dict, read_config_tree
from firmware_py.gait import GaitParams, gait_angles
from sim_harness import model as sim
from sim_harness import perturb as P

HARNESS_YAML = "sim_harness/configs/harness.yaml"
GAIT = GaitParams(0.3, 0.5, -1.2, 0.4, 1.0, 8)  # the shipped gait constants (docs/sim_model.md)


@pytest.fixture(scope="module")
def base():
    return sim.build_model()


@pytest.fixture(scope="module")
def nominal(base):
    return P.NominalPhysics.of(base)


# ------------------------------------------------------------------------------------------- parsing
def test_parse_perturb_reads_every_knob():
    text = ",".join(f"{k}={(kn.lo + kn.hi) / 2}" for k, kn in P.KNOBS.items())
    out = P.parse_perturb(text)
    assert set(out) == set(P.KNOBS) and all(isinstance(v, float) for v in out.values())
    assert P.parse_perturb("mass=1.2, camera_fps=15") == {"mass": 1.2, "camera_fps": 15.0}
    assert P.parse_perturb("") == {} and P.parse_perturb(None) == {}


@pytest.mark.parametrize("text, words", [
    ("friction=1.2", ["unknown knob 'friction'", "lateral_friction"]),
    ("mass=9", ["mass", "[0.25, 4]", "'9'"]),
    ("mass=nan", ["mass", "'nan'"]),
    ("camera_latency_s=inf", ["camera_latency_s", "'inf'"]),
    ("servo_speed=fast", ["servo_speed", "'fast'"]),
    ("pose_noise_m=-0.01", ["pose_noise_m", "[0, 0.2]"]),
    ("mass", ["KEY=VALUE"]),
    ("mass=1.1,mass=1.2", ["mass", "twice"]),
])
def test_parse_perturb_errors_are_one_typed_line(text, words):
    with pytest.raises(P.PerturbError) as err:
        P.parse_perturb(text)
    msg = str(err.value)
    assert isinstance(err.value, ValueError) and "\n" not in msg
    for w in words:
        assert w in msg


def test_sample_knobs_draws_inside_the_config_ranges():
    ranges = load_config(HARNESS_YAML).sim.randomization
    rng = np.random.default_rng(3)
    draws = [P.sample_knobs(rng, ranges) for _ in range(200)]
    for k in P.KNOBS:
        v = np.array([d[k] for d in draws])
        lo, hi = getattr(ranges, k)
        assert lo <= v.min() and v.max() <= hi and v.max() - v.min() > 0.5 * (hi - lo)
    assert P.sample_knobs(rng, {k: [1.0, 1.0] for k in P.KNOBS})["mass"] == 1.0


# -------------------------------------------------------------------------------------------- config
def _harness_dict():
    return read_config_tree(HARNESS_YAML)


@pytest.mark.parametrize("key, value, expected", [
    ("mass", [0.8, 5.0], "sim.randomization.mass[1]: expected float in [0.25, 4.0]"),
    ("camera_fps", [30, 10], "sim.randomization.camera_fps: expected [low, high] with low ≤ high"),
    ("pose_noise_m", [0.0], "sim.randomization.pose_noise_m: expected [low, high]"),
    ("wobble", [0, 1], "sim.randomization.wobble: expected one of the keys"),
])
def test_bad_randomization_ranges_name_file_and_key(key, value, expected):
    data = _harness_dict()
    data["sim"]["randomization"][key] = value
    with pytest.raises(ConfigError) as err:
        load_config_dict(data, HARNESS_YAML)
    assert expected in str(err.value) and HARNESS_YAML in str(err.value) and "\n" not in str(err.value)


def test_shipped_ranges_lie_inside_the_allowed_ranges_and_default_off():
    r = load_config(HARNESS_YAML).sim.randomization
    assert r.enabled is False
    for k, knob in P.KNOBS.items():
        lo, hi = getattr(r, k)
        assert knob.lo <= lo <= hi <= knob.hi


# ------------------------------------------------------------------------------------------ joint zeros
def test_joint_zero_errors_are_seeded_and_bounded():
    a = P.joint_zero_errors_rad({"joint_zero_error_rad": 0.05}, seed=7)
    assert a.shape == (8,) and np.max(np.abs(a)) == pytest.approx(0.05)
    assert np.array_equal(a, P.joint_zero_errors_rad({"joint_zero_error_rad": 0.05}, seed=7))
    assert not np.allclose(a, P.joint_zero_errors_rad({"joint_zero_error_rad": 0.05}, seed=8))
    assert np.allclose(P.joint_zero_errors_rad({"joint_zero_error_rad": 0.02}, seed=7), a * 0.4)  # same pattern
    assert np.all(P.joint_zero_errors_rad({}, seed=7) == 0.0)
    assert (a > 0).any() and (a < 0).any()


# ------------------------------------------------------------------------------------------- physics
def _gait_run(model, seconds=6.0):
    """Open-loop gait at φ_o = 0 from the origin: (head x travelled, mean |sideways slip speed| of the modules,
    mean joint tracking error, peak |joint speed|)."""
    d = mujoco.MjData(model)
    idx = sim.SnakeIndex.of(model)
    sim.reset(model, d, idx)
    n = sim.substeps(model, 0.02)
    slip, err, qd = [], [], []
    for k in range(int(seconds / 0.02)):
        q = gait_angles(GAIT, k * 0.02, 0.0)
        sim.set_joint_targets(d, idx, q)
        mujoco.mj_step(model, d, nstep=n)
        # sideways velocity of each axle centre: the world velocity along the module's y axis
        v = np.zeros(6)
        lat = []
        for b in idx.module_bodies:
            mujoco.mj_objectVelocity(model, d, mujoco.mjtObj.mjOBJ_BODY, int(b), v, 1)  # local frame
            lat.append(abs(v[4]))
        slip.append(np.mean(lat))
        err.append(np.sqrt(np.mean((sim.joint_angles(d, idx) - q) ** 2)))
        qd.append(np.max(np.abs(d.qvel[idx.joint_dof])))
    return float(sim.head_pose(d, idx)[0]), float(np.mean(slip)), float(np.mean(err)), float(np.max(qd))


@pytest.fixture(scope="module")
def nominal_run(base):
    return _gait_run(base)


def test_perturbed_model_leaves_the_base_alone(base, nominal):
    before = copy.copy(base)
    m = P.perturbed_model({"mass": 1.3, "lateral_friction": 0.5, "servo_speed": 0.6}, base, nominal)
    assert m is not base
    for name in ("body_mass", "pair_friction", "dof_damping", "actuator_forcerange"):
        assert np.array_equal(getattr(base, name), getattr(before, name))
    # applying again starts from the nominal model, not from the previous perturbation
    P.apply_physics(m, {"mass": 1.3}, nominal)
    P.apply_physics(m, {"mass": 1.3}, nominal)
    assert m.body_mass[nominal.robot_bodies].sum() == pytest.approx(1.3 * base.body_mass[nominal.robot_bodies].sum())
    P.apply_physics(m, {}, nominal)
    for name in ("body_mass", "body_inertia", "pair_friction", "dof_damping", "actuator_forcerange"):
        assert np.allclose(getattr(m, name), getattr(base, name))


def test_mass_scales_every_module_and_its_inertia(base, nominal, nominal_run):
    m = P.perturbed_model({"mass": 1.3}, base, nominal)
    assert m.body_mass[nominal.robot_bodies].sum() == pytest.approx(1.3 * 3.744)
    assert np.allclose(m.body_inertia[nominal.robot_bodies], 1.3 * base.body_inertia[nominal.robot_bodies])
    boards = np.setdiff1d(np.arange(1, base.nbody), nominal.robot_bodies)
    assert np.array_equal(m.body_mass[boards], base.body_mass[boards])
    head = int(nominal.robot_bodies[0])
    assert m.body_subtreemass[head] == pytest.approx(1.3 * base.body_subtreemass[head])  # mj_setConst ran
    x, _, err, _ = _gait_run(m)
    # heavier links lag the same servos more; friction scales with weight, so the distance hardly changes
    assert err > 1.15 * nominal_run[2]
    assert x != pytest.approx(nominal_run[0], abs=1e-6)


def test_lower_lateral_friction_slips_sideways_more(base, nominal, nominal_run):
    m = P.perturbed_model({"lateral_friction": 0.3}, base, nominal)
    assert np.allclose(m.pair_friction[:, 0], 0.3) and np.allclose(m.pair_friction[:, 1], 0.02)
    x, slip, _, _ = _gait_run(m)
    assert slip > 1.5 * nominal_run[1]
    assert x < 0.9 * nominal_run[0]  # the wave's push leaks into sideways slip


def test_higher_axial_friction_brakes_the_rolling(base, nominal, nominal_run):
    m = P.perturbed_model({"axial_friction": 3.0}, base, nominal)
    assert np.allclose(m.pair_friction[:, 1], 0.06) and np.allclose(m.pair_friction[:, 0], 1.0)
    assert _gait_run(m)[0] < 0.9 * nominal_run[0]


def _step_response(model, step_rad=1.0, seconds=0.4):
    """Joint 4 commanded from 0 to step_rad: (peak joint speed rad/s, peak |actuator force| N·m)."""
    d = mujoco.MjData(model)
    idx = sim.SnakeIndex.of(model)
    sim.reset(model, d, idx)
    q = np.zeros(8)
    q[3] = step_rad
    sim.set_joint_targets(d, idx, q)
    speed, force = 0.0, 0.0
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, d)
        speed = max(speed, abs(d.qvel[idx.joint_dof[3]]))
        force = max(force, abs(d.actuator_force[idx.joint_act[3]]))
    return speed, force


def test_servo_speed_slows_joint_tracking(base, nominal, nominal_run):
    m = P.perturbed_model({"servo_speed": 0.6}, base, nominal)
    assert np.allclose(m.dof_damping[nominal.joint_dof], 0.21 / 0.6)
    v_nom, _ = _step_response(base)
    v, _ = _step_response(m)
    assert v < 0.75 * v_nom  # the torque-speed line's no-load speed, scaled
    assert _gait_run(m)[2] > 1.3 * nominal_run[2]


def test_servo_torque_caps_the_force(base, nominal):
    m = P.perturbed_model({"servo_torque": 0.6}, base, nominal)
    assert np.allclose(m.actuator_forcerange[nominal.joint_act], [[-0.96, 0.96]] * 8)
    assert m.actuator_forcerange[sim.SnakeIndex.of(m).pan_act][1] == 1.5  # the pan servo is not a joint servo
    _, f_nom = _step_response(base)
    _, f = _step_response(m)
    assert f_nom == pytest.approx(1.6, rel=1e-3) and f == pytest.approx(0.96, rel=1e-3)


# ------------------------------------------------------------------------------------ harness-only knobs
def test_exposure_is_a_camera_twin_knob_not_a_training_range():
    assert P.parse_perturb("exposure_ms=10,mass=1.1") == {"exposure_ms": 10.0, "mass": 1.1}
    assert "exposure_ms" not in P.KNOBS and "exposure_ms" in P.HARNESS_KNOBS  # the envs render no frames
    rng = np.random.default_rng(0)
    assert "exposure_ms" not in P.sample_knobs(rng, load_config(HARNESS_YAML).sim.randomization)
    with pytest.raises(P.PerturbError, match=r"exposure_ms: expected a number in \[0.1, 100\] ms"):
        P.parse_perturb("exposure_ms=500")
