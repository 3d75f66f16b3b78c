"""dpf_sim.mujoco_engine: the MuJoCo contact simulation against the native plant, the load
rule of the casters, slip on a slippery floor, the motor curve, and the Engine protocol."""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import pytest

from dpf_sim import model
from dpf_sim.engine import Engine, NativeEngine, is_finite_observation
from dpf_sim.engines import ENGINES, make_engine
from dpf_sim.params import PlantOptions, RobotParams

mujoco_engine = pytest.importorskip('dpf_sim.mujoco_engine')
MujocoEngine = mujoco_engine.MujocoEngine
MujocoOptions = mujoco_engine.MujocoOptions
GRAVITY = mujoco_engine.GRAVITY

P = RobotParams()
PERIOD = 0.01
ROOT = Path(__file__).resolve().parents[1]


def _loads(engine: MujocoEngine) -> dict[str, float]:
    loads = engine.contact_loads()
    return {'wheel': 0.5 * (loads['right_wheel'] + loads['left_wheel']),
            'front': loads.get('caster_front_right', 0.0) + loads.get('caster_front_left', 0.0),
            'rear': loads.get('caster_rear_right', 0.0) + loads.get('caster_rear_left', 0.0)}


@pytest.mark.parametrize('payload', [None, (20.0, 0.6), (40.0, -0.8)],
                         ids=['platform', 'payload_ahead', 'payload_behind'])
def test_casters_on_the_centre_of_mass_side_carry_g_sx_over_half_a(payload) -> None:
    """At rest: the caster pair on the side of the centre of mass carries ``g |s_x| / (a/2)``
    (moment balance about the axle), the other pair nothing, each wheel half the rest."""
    options = PlantOptions() if payload is None else PlantOptions(
        payload_mass=payload[0], payload_x=payload[1])
    engine = MujocoEngine(P, options)
    for _ in range(20):
        engine.step(0.0, 0.0, PERIOD)
    mp = model.mass_properties(P, options)
    casters = GRAVITY * abs(mp.s_x) / (0.5 * P.a)
    wheel = 0.5 * (mp.m * GRAVITY - casters)
    loads = _loads(engine)
    near, far = ('front', 'rear') if mp.s_x >= 0.0 else ('rear', 'front')
    assert loads['wheel'] == pytest.approx(wheel, rel=1e-3)
    assert loads[near] == pytest.approx(casters, rel=1e-3)
    assert loads[far] == 0.0
    assert mujoco_engine.static_loads(P, options) == pytest.approx((wheel, casters))
    if payload is None:
        assert wheel == pytest.approx(112.8, abs=0.1)       # the shipped LABMATE


def test_six_rigid_contacts_split_the_load_anyhow() -> None:
    """Why the far casters are lifted: with all four on the floor the split is whatever the
    soft contacts make of it, and the wheels carry a fraction of their share."""
    engine = MujocoEngine(P, model_options=MujocoOptions(caster_clearance=0.0))
    for _ in range(20):
        engine.step(0.0, 0.0, PERIOD)
    assert _loads(engine)['wheel'] < 0.5 * mujoco_engine.static_loads(P)[0]


PROFILES: dict[str, Callable[[float], tuple[float, float]]] = {
    'straight': lambda t: (2.0, 2.0),
    'turn': lambda t: (2.0, -2.0),
    'mixed': lambda t: (3.0 + 2.0 * math.sin(2.0 * t), 1.0 - 1.5 * math.sin(1.3 * t + 0.5)),
}


def relative_errors(profile: Callable[[float], tuple[float, float]], seconds: float = 3.0,
                    options: PlantOptions | None = None) -> tuple[float, float]:
    """Largest difference of forward speed and of yaw rate between the engines over
    ``seconds``, each over the largest magnitude the native plant reaches."""
    options = options or PlantOptions(torque_limit=20.0)
    ours, native = MujocoEngine(P, options), NativeEngine(P, options, substeps=4)
    dv = dw = peak_v = peak_w = 0.0
    for k in range(round(seconds / PERIOD)):
        tau = profile(k * PERIOD)
        assert ours.step(*tau, PERIOD) and native.step(*tau, PERIOD)
        a, b = ours.observe(), native.observe()
        dv, dw = max(dv, abs(a.v - b.v)), max(dw, abs(a.w - b.w))
        peak_v, peak_w = max(peak_v, abs(b.v)), max(peak_w, abs(b.w))
    return dv / peak_v, (dw / peak_w if peak_w > 0.0 else dw)


@pytest.mark.parametrize('name', sorted(PROFILES))
def test_open_loop_speed_and_yaw_rate_match_the_native_plant_within_2_percent(name) -> None:
    """mu 1, torques of at most 5 N m (grip needs about 17 N m per wheel): the contact model
    follows eq. (12) within 2 % of each quantity's peak over 3 s (README, "The MuJoCo
    engine", for the numbers and what the rest is)."""
    err_v, err_w = relative_errors(PROFILES[name])
    assert err_v < 0.02 and err_w < 0.02, (err_v, err_w)


def test_the_difference_is_the_contact_softness() -> None:
    """The remaining difference is MuJoCo's soft friction: it shrinks with the contact time
    constant (a stiffer contact), so no other modelling difference is as large."""
    err_soft = relative_errors(PROFILES['turn'], 1.0)[0]

    def stiff(profile: Callable[[float], tuple[float, float]]) -> float:
        options = PlantOptions(torque_limit=20.0)
        stiff_model = MujocoOptions(timestep=0.00025, contact_timeconst=0.001)
        ours, native = MujocoEngine(P, options, model_options=stiff_model), NativeEngine(P,
                                                                                          options)
        worst = 0.0
        for k in range(100):
            tau = profile(k * PERIOD)
            ours.step(*tau, PERIOD)
            native.step(*tau, PERIOD)
            worst = max(worst, abs(ours.observe().v - native.observe().v))
        return worst / abs(native.observe().v)

    assert stiff(PROFILES['turn']) < 0.4 * err_soft


def _coulomb_acceleration(mu: float, p: RobotParams) -> float:
    """Both wheels sliding forward: ``m a = mu N_axle``, the acceleration moving load onto the
    axle (centre of mass at axle height ``r``; moments about the axle's floor line):
    ``N_casters (a/2) = g s_x - m a r``, so

        a = mu g (m - s_x / (a/2)) / (m (1 - mu r / (a/2)))
    """
    half, s_x = 0.5 * p.a, p.m_c * p.d
    return mu * GRAVITY * (p.m - s_x / half) / (p.m * (1.0 - mu * p.r / half))


def _spin_up(slip_accel: float) -> tuple[MujocoEngine, list[float], float]:
    """1 s of a 15 N m step at mu 0.3 (grip ends near 5 N m per wheel): the engine, the
    forward speeds and the largest height change of base_link (a hop)."""
    engine = MujocoEngine(P, PlantOptions(torque_limit=20.0), mu=0.3,
                          model_options=MujocoOptions(slip_accel=slip_accel))
    rest = float(engine.data.qpos[2])
    hop = 0.0
    speeds = []
    for _ in range(100):
        engine.step(15.0, 15.0, PERIOD)
        hop = max(hop, abs(float(engine.data.qpos[2]) - rest))
        speeds.append(engine.observe().v)
    return engine, speeds, hop


def test_beyond_grip_at_mu_0_3_the_wheels_spin_and_the_chassis_slides_at_mu_g() -> None:
    """The wheel rates times r run far ahead of the chassis, which accelerates at the Coulomb
    value; the motors apply what their curve allows at the wheel rate (``effort``), not the
    command; the wheels stay on the floor."""
    engine, speeds, hop = _spin_up(MujocoOptions().slip_accel)
    obs = engine.observe()
    rim = 0.5 * P.r * (obs.wheel_velocity[0] + obs.wheel_velocity[1])
    assert rim - obs.v > 10.0                               # slip, visible in the observation
    accel = (speeds[-1] - speeds[49]) / 0.5
    assert accel == pytest.approx(_coulomb_acceleration(0.3, P), rel=0.02)
    curve = mujoco_engine.motor_torque(15.0, obs.wheel_velocity[0], 20.0, 150.0)
    assert obs.effort[0] == pytest.approx(curve, rel=0.02) and obs.effort[0] < 10.0
    assert hop < 2e-4


def test_with_mujocos_own_friction_reference_a_spinning_wheel_hops() -> None:
    """What ``slip_accel`` is for: with MuJoCo's reference (``slip_accel = 0``) the sliding
    wheels are pushed off the floor by millimetres (module docstring, "Sliding")."""
    assert _spin_up(0.0)[2] > 1e-3


def test_a_turn_beyond_grip_slides_sideways() -> None:
    """Spinning on the spot beyond grip at mu 0.3: base_link moves sideways (``v_lat``), which
    the native plant's exact rolling never does."""
    engine = MujocoEngine(P, PlantOptions(torque_limit=20.0), mu=0.3)
    lateral = 0.0
    for _ in range(150):
        engine.step(12.0, -12.0, PERIOD)
        lateral = max(lateral, abs(engine.observe().v_lat))
    assert lateral > 0.1


def test_motor_curve() -> None:
    torque = mujoco_engine.motor_torque
    assert torque(30.0, 0.0, 20.0, 150.0) == 20.0                  # stall: the current limit
    assert torque(30.0, 75.0, 20.0, 150.0) == pytest.approx(10.0)   # half the no-load speed
    assert torque(5.0, 75.0, 20.0, 150.0) == 5.0                    # within the curve
    assert torque(0.0, 200.0, 20.0, 150.0) == pytest.approx(-20.0 / 3.0)   # beyond: it brakes
    assert torque(-30.0, 75.0, 20.0, 150.0) == -20.0                # braking: the full limit
    assert torque(-30.0, -75.0, 20.0, 150.0) == pytest.approx(-10.0)
    assert torque(1e3, 1e3, math.inf, 150.0) == 1e3                 # no limit
    assert torque(30.0, 1e3, 20.0, math.inf) == 20.0                # a flat limit


def test_reset_puts_base_link_there_moving_straight() -> None:
    engine: Engine = MujocoEngine(P)
    engine.reset(1.0, -2.0, 0.4, speed=0.8)
    obs = engine.observe()
    assert (obs.x, obs.y, obs.yaw) == pytest.approx((1.0, -2.0, 0.4), abs=1e-9)
    assert obs.v == pytest.approx(0.8) and obs.v_lat == pytest.approx(0.0, abs=1e-9)
    assert obs.wheel_velocity == pytest.approx((0.8 / P.r, 0.8 / P.r))
    engine.step(0.0, 0.0, PERIOD)
    after = engine.observe()
    assert after.x == pytest.approx(1.0 + 0.8 * PERIOD * math.cos(0.4), abs=2e-4)
    assert abs(after.v - 0.8) < 1e-3                          # it lands on its contacts at rest


def test_the_command_delay_and_reset_forget_the_commands_in_flight() -> None:
    engine = MujocoEngine(P, PlantOptions(command_delay=1, torque_limit=20.0))
    engine.step(5.0, 5.0, PERIOD)
    assert engine.observe().effort == (0.0, 0.0)
    engine.step(0.0, 0.0, PERIOD)
    assert engine.observe().effort == pytest.approx((5.0, 5.0))
    engine.step(5.0, 5.0, PERIOD)
    engine.reset(0.0, 0.0, 0.0)
    engine.step(0.0, 0.0, PERIOD)
    assert engine.observe().effort == (0.0, 0.0)


@pytest.mark.parametrize('tau', [1e9, math.nan, math.inf])
def test_a_step_that_diverges_puts_the_robot_at_rest_at_its_last_pose(tau) -> None:
    engine = MujocoEngine(P)
    engine.reset(3.0, 4.0, 1.0, speed=1.0)
    before = engine.observe()
    assert not engine.step(tau, -tau, PERIOD)
    after = engine.observe()
    assert is_finite_observation(after._replace(effort=(0.0, 0.0)))
    assert (after.x, after.y, after.yaw) == pytest.approx((before.x, before.y, before.yaw))
    assert after.v == after.w == 0.0
    assert engine.step(0.0, 0.0, PERIOD)                      # and it goes on from there


def test_a_payload_set_while_driving_keeps_the_motion_and_moves_the_load() -> None:
    engine = MujocoEngine(P, PlantOptions(torque_limit=20.0))
    engine.reset(0.0, 0.0, 0.0, speed=1.0)
    for _ in range(10):
        engine.step(0.0, 0.0, PERIOD)
    before = engine.observe()
    engine.set_options(PlantOptions(torque_limit=20.0, payload_mass=30.0, payload_x=0.5))
    engine.step(0.0, 0.0, PERIOD)
    after = engine.observe()
    assert after.v == pytest.approx(before.v, abs=2e-3)
    assert after.x == pytest.approx(before.x + before.v * PERIOD, abs=1e-3)
    for _ in range(30):
        engine.step(0.0, 0.0, PERIOD)
    loads = _loads(engine)
    assert loads['front'] == pytest.approx(GRAVITY * (P.m_c * P.d + 15.0) / (0.5 * P.a),
                                           rel=0.01)


def test_viscous_wheel_friction_is_the_joints_damping() -> None:
    """A free-rolling robot with ``wheel_friction`` slows as the native plant does."""
    options = PlantOptions(wheel_friction=0.5)
    ours, native = MujocoEngine(P, options), NativeEngine(P, options, substeps=4)
    for engine in (ours, native):
        engine.reset(0.0, 0.0, 0.0, speed=2.0)
        for _ in range(100):
            engine.step(0.0, 0.0, PERIOD)
    assert native.observe().v < 1.9
    assert ours.observe().v == pytest.approx(native.observe().v, rel=0.01)


def test_floor_friction_comes_from_the_options_when_they_have_it() -> None:
    floor = mujoco_engine.floor_friction
    assert floor(PlantOptions()) == 1.0
    assert floor(SimpleNamespace(mu=0.4)) == 0.4                   # PlantOptions with a mu
    assert floor(SimpleNamespace(mu=0.4), 0.2) == 0.2              # the argument wins
    with pytest.raises(ValueError, match='mu'):
        floor(PlantOptions(), -1.0)
    assert MujocoEngine(P, mu=0.3).mu == 0.3


def test_model_options_are_checked() -> None:
    with pytest.raises(ValueError, match='no_load_speed'):
        MujocoOptions(no_load_speed=0.0)
    with pytest.raises(ValueError, match='two steps'):
        MujocoOptions(timestep=0.005)
    with pytest.raises(ValueError, match='noslip_iterations'):
        MujocoOptions(noslip_iterations=-1)
    with pytest.raises(ValueError, match='substeps'):
        MujocoEngine(P, substeps=0)


def test_make_engine_knows_both_and_names_the_choices() -> None:
    assert ENGINES == ('native', 'mujoco')
    assert isinstance(make_engine('native', P, PlantOptions(), substeps=2), NativeEngine)
    engine = make_engine('mujoco', P, PlantOptions(), substeps=2, mu=0.5)
    assert isinstance(engine, MujocoEngine) and engine.name == 'mujoco' and engine.mu == 0.5
    with pytest.raises(ValueError, match="unknown engine 'bullet'; choices: native, mujoco"):
        make_engine('bullet', P, PlantOptions())
    with pytest.raises(TypeError, match='native takes no options'):
        make_engine('native', P, PlantOptions(), mu=0.5)


def test_the_package_imports_without_mujoco() -> None:
    """With MuJoCo missing, dpf_sim and the factory import; asking for it says what to do."""
    script = (
        'import sys\n'
        'sys.modules["mujoco"] = None\n'
        'import dpf_sim, dpf_sim.engine, dpf_sim.engines\n'
        'from dpf_sim.params import RobotParams\n'
        'dpf_sim.engines.make_engine("native", RobotParams())\n'
        'try:\n'
        '    dpf_sim.engines.make_engine("mujoco", RobotParams())\n'
        'except ImportError as err:\n'
        '    print(err)\n'
    )
    proc = subprocess.run([sys.executable, '-c', script], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'needs the mujoco package' in proc.stdout


def test_mujoco_warnings_go_to_the_log_not_a_file(tmp_path, monkeypatch, caplog) -> None:
    monkeypatch.chdir(tmp_path)
    engine = MujocoEngine(P)
    engine.step(1e9, 1e9, PERIOD)
    assert not (tmp_path / 'MUJOCO_LOG.TXT').exists()
    assert any('MuJoCo' in r.getMessage() for r in caplog.records)
