"""Wheel slip in the plant (``PlantOptions.slip``): normal loads, the friction law, energy, cases
worked by hand, the rolling limit, scalar against batch, the engine's observation.

The hand cases use the LABMATE: ``m = 32`` kg, ``N_r = N_l = 112.8`` N (``s_x = 9`` kg m over
``a/2 = 1`` m leaves ``88.3`` N on the front casters), ``r = 0.15`` m, ``I_w = 0.005`` kg m^2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_sim import model
from dpf_sim.contact import GRAVITY, contact_loads, slip_constants
from dpf_sim.engine import NativeEngine
from dpf_sim.integrate import BatchPlant, Plant
from dpf_sim.params import PlantOptions, RobotParams
from dpf_sim.slip import FLOAT, derivative, solve_mode

P = RobotParams()
SLIPPERY = PlantOptions(slip=True, mu=0.3)
PAYLOAD = dict(payload_mass=12.0, payload_x=0.4, payload_y=-0.25, payload_inertia=1.5)


def _torques(count: int, scale: float, seed: int = 3, hold: int = 25
             ) -> list[tuple[float, float]]:
    rng = np.random.default_rng(seed)
    levels = rng.uniform(-scale, scale, (count // hold + 1, 2))
    return [(float(levels[k // hold, 0]), float(levels[k // hold, 1])) for k in range(count)]


def _moving(p: RobotParams = P, speed: float = 1.5, yaw_rate: float = 0.8) -> tuple[float, ...]:
    return model.state_from_pose(0.3, -0.2, 0.4, p, speed=speed, yaw_rate=yaw_rate)


# --- normal loads --------------------------------------------------------------------------

def test_labmate_loads_and_traction_torques() -> None:
    loads = contact_loads(P)
    assert loads.right == pytest.approx(112.815) and loads.left == loads.right
    assert loads.casters == pytest.approx(GRAVITY * 30.0 * 0.3 / 1.0)
    assert loads.axle + loads.casters == pytest.approx(P.m * GRAVITY, rel=1e-15)
    assert 1.0 * loads.right * P.r == pytest.approx(16.92, abs=0.01)      # mu N r at mu 1
    assert 0.3 * loads.right * P.r == pytest.approx(5.077, abs=0.001)     # and at 0.3


@pytest.mark.parametrize('payload', [PAYLOAD, dict(payload_mass=40.0, payload_x=-0.9),
                                     dict(payload_mass=5.0, payload_y=0.7)])
def test_loads_hold_the_platform_in_static_equilibrium(payload: dict[str, float]) -> None:
    """Forces and moments on the platform at rest balance, with the casters at
    ``(+-a/2, +-b)`` split between left and right as the wheels are."""
    options = PlantOptions(**payload)
    loads = contact_loads(P, options)
    mp = model.mass_properties(P, options)
    side = 1.0 if mp.s_x > 0 else -1.0            # the loaded caster pair
    left_share = loads.left / loads.axle
    contacts = [(0.0, -P.b, loads.right), (0.0, P.b, loads.left),
                (side * P.a / 2, P.b, left_share * loads.casters),
                (side * P.a / 2, -P.b, (1.0 - left_share) * loads.casters)]
    weight = mp.m * GRAVITY
    assert sum(n for _, _, n in contacts) == pytest.approx(weight, rel=1e-14)
    assert sum(n * x for x, _, n in contacts) == pytest.approx(GRAVITY * mp.s_x, abs=1e-9)
    assert sum(n * y for _, y, n in contacts) == pytest.approx(GRAVITY * mp.s_y, abs=1e-9)
    assert min(n for _, _, n in contacts) >= 0.0


@pytest.mark.parametrize('payload, where', [
    (dict(payload_mass=100.0, payload_x=1.5), 'beyond the casters'),
    (dict(payload_mass=100.0, payload_x=-1.5), 'beyond the casters'),
    (dict(payload_mass=100.0, payload_y=1.0), 'outside the track'),
])
def test_a_centre_of_mass_that_tips_the_robot_is_refused(payload: dict[str, float],
                                                          where: str) -> None:
    tipping = PlantOptions(slip=True, **payload)
    with pytest.raises(ValueError, match=where):
        contact_loads(P, tipping)
    with pytest.raises(ValueError, match='tips over'):
        Plant(P, tipping)
    with pytest.raises(ValueError, match='tips over'):
        BatchPlant([P, P], [SLIPPERY, tipping])
    plant = Plant(P, SLIPPERY)
    with pytest.raises(ValueError, match='tips over'):
        plant.set_options(tipping)
    assert plant.options == SLIPPERY            # nothing changed
    engine = NativeEngine(P, SLIPPERY)
    engine.reset(1.0, 2.0, 0.0, speed=0.5)
    state = engine.state
    with pytest.raises(ValueError, match='tips over'):
        engine.set_options(tipping)
    assert engine.options == SLIPPERY and engine.state == state
    Plant(P, PlantOptions(**payload))           # without slip the loads play no part


def test_slip_options_validate() -> None:
    for mu in (0.0, -1.0, math.nan, math.inf, 'x'):
        with pytest.raises(ValueError, match='mu'):
            PlantOptions(slip=True, mu=mu)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match='slip'):
        PlantOptions(slip=1)  # type: ignore[arg-type]
    assert PlantOptions().slip is False and PlantOptions().mu == 1.0


# --- the rolling limit ---------------------------------------------------------------------

def test_rolling_dynamics_of_the_slip_model_are_eq12() -> None:
    """The Newton-Euler model of the chassis and the wheels, with all three contacts stuck,
    gives the reduced dynamics of eq. (12): the same derivative as the plant without slip."""
    rng = np.random.default_rng(7)
    for options in (PlantOptions(slip=True, mu=1e9),
                    PlantOptions(slip=True, mu=1e9, wheel_friction=0.3, coulomb_friction=0.4,
                                 **PAYLOAD)):
        rolling = Plant(P, PlantOptions(**{**options.__dict__, 'slip': False}))
        k = slip_constants(P, options)
        for _ in range(20):
            x = (*rng.uniform(-3, 3, 3), *rng.uniform(-1, 1, 2), *rng.uniform(-20, 20, 2))
            tau = tuple(rng.uniform(-20, 20, 2))
            state = model.slip_state(x)
            mode = solve_mode(k, state, *tau, FLOAT)
            assert (mode.stick_r, mode.stick_l, mode.stick_t) == (True, True, True)
            ours = derivative(k, mode, state, *tau, FLOAT)
            eq12 = rolling.derivative(x, *tau)
            assert np.allclose(ours[:7], eq12, rtol=1e-12, atol=1e-12)
            assert ours[7:] == [0.0, 0.0, 0.0]


def test_kinetic_energy_of_a_rolling_slip_state_is_the_reduced_one() -> None:
    """``1/2 m (u^2 + s^2) + s_x w s - s_y w u + 1/2 i_o w^2 + 1/2 i_w |omega|^2`` with zero
    slips is ``1/2 nu^T H nu``; a lateral slide adds its own energy."""
    options = PlantOptions(**PAYLOAD)
    x = _moving(speed=1.3, yaw_rate=-0.7)
    rolling = model.kinetic_energy(x, P, options)
    assert model.kinetic_energy(model.slip_state(x), P, options) == pytest.approx(rolling,
                                                                                rel=1e-14)
    drifting = (*x, 0.0, 0.0, 0.5)
    mp = model.mass_properties(P, options)
    extra = 0.5 * mp.m * 0.25 + mp.s_x * model.yaw_rate(x[5], x[6], P) * 0.5
    assert model.kinetic_energy(drifting, P, options) == pytest.approx(rolling + extra,
                                                                       rel=1e-14)


@pytest.mark.parametrize('options', [PlantOptions(),
                                     PlantOptions(wheel_friction=0.2, coulomb_friction=0.5,
                                                  torque_limit=30.0, **PAYLOAD)])
def test_with_a_large_mu_the_plant_is_the_rolling_plant(options: PlantOptions) -> None:
    """Slip on with ``mu = 1e6`` against slip off: the same run to 1e-9 m (in fact to the
    bit: every substep rolls, and rolling is the RK4 without slip), the slips stay zero."""
    rolling, slipping = Plant(P, options), Plant(P, PlantOptions(**{**options.__dict__,
                                                                    'slip': True, 'mu': 1e6}))
    x = y = _moving()
    for tau in _torques(1000, 60.0):
        x = rolling.step(x, tau, 0.01, 2)
        y = slipping.step(y, tau, 0.01, 2)
    assert max(abs(a - b) for a, b in zip(x, y[:7], strict=True)) <= 1e-9
    assert y[7:] == (0.0, 0.0, 0.0)
    assert math.hypot(x[0], x[1]) > 5.0                 # the run does go somewhere
    batch = BatchPlant(P, PlantOptions(**{**options.__dict__, 'slip': True, 'mu': 1e6}))
    xb = np.array([_moving()])
    for tau in _torques(1000, 60.0):
        xb = batch.step(xb, tau, 0.01, 2)
    assert np.abs(xb[0, :7] - np.array(x)).max() <= 1e-9 and not xb[0, 7:].any()


# --- cases by hand -------------------------------------------------------------------------

def test_torque_step_beyond_the_limit_from_rest() -> None:
    """Equal torques beyond what the contacts carry, from rest on a line: both wheels spin
    (``sigma < 0``), each floor contact pushes forward with the kinetic ``mu N_i``, no yaw, no
    lateral force. Chassis: ``m u' = mu (N_r + N_l)``, i.e. ``u' = mu g N_axle / (m g)``
    (7.05 m/s^2 at mu 1, 2.12 at 0.3: the casters carry the rest of the weight); a wheel:
    ``I_w omega' = tau - r mu N_i``. Both constant: RK4 is exact."""
    loads = contact_loads(P)
    for mu, tau in ((1.0, 25.0), (0.3, 8.0)):
        plant = Plant(P, PlantOptions(slip=True, mu=mu))
        x = model.slip_state(model.state_from_pose(0.0, 0.0, 0.0, P))
        for _ in range(50):
            x = plant.step(x, (tau, tau), 0.01, 2)
        t = 0.5
        accel = mu * loads.axle / P.m
        spin = (tau - mu * loads.right * P.r) / P.I_w
        v, v_lat, w = model.chassis_twist(x, P)
        assert v == pytest.approx(accel * t, rel=1e-12) and v_lat == 0.0
        assert abs(w) < 1e-12 and abs(x[2]) < 1e-12
        assert x[5] == pytest.approx(spin * t, rel=1e-12) and x[6] == pytest.approx(x[5])
        assert x[7] == pytest.approx(accel * t - P.r * spin * t, rel=1e-12)
        assert x[0] - P.d == pytest.approx(0.5 * accel * t * t, rel=1e-12)
    assert 1.0 * loads.axle / P.m == pytest.approx(7.0509, abs=1e-4)
    assert 0.3 * loads.axle / P.m == pytest.approx(2.1153, abs=1e-4)


def test_the_torque_that_starts_a_spin() -> None:
    """Rolling from rest at acceleration ``a`` needs ``F_i = m a / 2`` at each contact and
    ``tau = I_w a / r + r F_i``: the wheels slip beyond ``tau* = mu N (r + 2 I_w / (m r))``."""
    n = contact_loads(P).right
    threshold = 0.3 * n * (P.r + 2.0 * P.I_w / (P.m * P.r))
    plant = Plant(P, SLIPPERY)
    rest = model.state_from_pose(0.0, 0.0, 0.0, P)
    below = plant.step(rest, (0.999 * threshold, 0.999 * threshold), 0.01)
    above = plant.step(rest, (1.001 * threshold, 1.001 * threshold), 0.01)
    assert below[7:] == (0.0, 0.0, 0.0)
    assert above[7] < 0.0 and above[8] < 0.0 and above[9] == 0.0


def test_a_spinning_wheel_grips_again_where_its_slip_ends() -> None:
    """At rest with both wheels spinning at ``omega_0`` and no torque, friction slows the wheels
    (``I_w omega' = -r mu N``) and pushes the chassis (``m u' = 2 mu N``) until the slip
    ``sigma = u - r omega`` reaches zero at ``t* = r omega_0 / (2 mu N / m + r^2 mu N / I_w)``;
    from then on the robot rolls at ``u* = 2 mu N t* / m``. The step that holds ``t*`` is
    split there."""
    n, mu, omega0 = contact_loads(P).right, 0.3, 15.0
    rate = 2.0 * mu * n / P.m + P.r**2 * mu * n / P.I_w
    t_star = P.r * omega0 / rate
    u_star = 2.0 * mu * n * t_star / P.m
    assert 0.01 < t_star < 0.02
    plant = Plant(P, SLIPPERY)
    x = (P.d, 0.0, 0.0, 0.0, 0.0, omega0, omega0, -P.r * omega0, -P.r * omega0, 0.0)
    x = plant.step(x, (0.0, 0.0), 0.01)
    assert x[7] < 0.0                                    # still spinning after 10 ms
    x = plant.step(x, (0.0, 0.0), 0.01)
    assert x[7:] == (0.0, 0.0, 0.0)                      # gripping after 20 ms
    assert model.chassis_twist(x, P)[0] == pytest.approx(u_star, rel=1e-12)
    assert x[5] == pytest.approx(u_star / P.r, rel=1e-12)
    position = P.d + 0.5 * u_star * t_star + u_star * (0.02 - t_star)
    assert x[0] == pytest.approx(position, rel=1e-12)
    lost = model.kinetic_energy((P.d, 0.0, 0.0, 0.0, 0.0, omega0, omega0, -P.r * omega0,
                                 -P.r * omega0, 0.0), P) - model.kinetic_energy(x, P)
    # kinetic friction over the slip distance: 2 mu N * (mean slip speed r omega0 / 2) t*
    assert lost == pytest.approx(2.0 * mu * n * 0.5 * P.r * omega0 * t_star, rel=1e-9)


# --- energy --------------------------------------------------------------------------------

@pytest.mark.parametrize('options', [SLIPPERY,
                                     PlantOptions(slip=True, mu=0.5, wheel_friction=0.1,
                                                  coulomb_friction=0.3, **PAYLOAD)])
def test_sliding_dissipates_and_never_creates_energy(options: PlantOptions) -> None:
    """Along a run that slides in every direction: the change of kinetic energy equals the
    work of the motors, of the bearing friction and of the floor friction (trapezoids over 1 ms
    samples, the contact forces from :meth:`Plant.contact_forces`), the floor's power is
    never positive and its work is a loss."""
    plant, dt = Plant(P, options), 0.001
    x = model.slip_state(_moving(speed=2.5, yaw_rate=2.0))   # beyond the lateral grip
    torques = _torques(4000, 25.0, hold=200)

    def powers(state: tuple[float, ...], tau: tuple[float, float]) -> tuple[float, float,
                                                                            float]:
        f = plant.contact_forces(state, tau)
        tau_r, tau_l = plant.saturate(*tau)
        fr_r, fr_l = plant.friction_torque(state[5], state[6])
        return (tau_r * state[5] + tau_l * state[6], fr_r * state[5] + fr_l * state[6],
                f[0] * state[7] + f[1] * state[8] + f[2] * state[9])

    work = np.zeros(3)
    slid = np.zeros(3, dtype=bool)
    energy0 = model.kinetic_energy(x, P, options)
    for tau in torques:
        before = powers(x, tau)
        new = plant.step(x, tau, dt)
        after = powers(new, tau)
        assert before[2] <= 1e-9 and after[2] <= 1e-9
        work += 0.5 * dt * (np.array(before) + np.array(after))
        slid |= np.array(new[7:]) != 0.0
        x = new
    change = model.kinetic_energy(x, P, options) - energy0
    assert slid.all()
    assert work[2] < -0.1 * abs(work[0])                   # a real loss
    assert change == pytest.approx(work.sum(), abs=1e-4 * np.abs(work).sum())


# --- scalar and batch ----------------------------------------------------------------------

def test_batch_equals_plant_with_slip() -> None:
    """Per-robot parameters and options (one robot without slip among them), runs that
    slide: the batch's states are the scalar plant's to 1e-12 relative."""
    params = [P, RobotParams(d=0.1, b=0.5), P, P.with_mass_factors(2.0, 2.0), P]
    options = [SLIPPERY,
               PlantOptions(slip=True, mu=0.5, wheel_friction=0.2, coulomb_friction=0.5,
                            **PAYLOAD),
               PlantOptions(torque_limit=25.0),
               PlantOptions(slip=True, mu=0.4, torque_limit=18.0),
               PlantOptions(slip=True, mu=0.2, wheel_friction=0.5)]
    plants = [Plant(p, o) for p, o in zip(params, options, strict=True)]
    scalar = [_moving(p, 1.0 + i, 0.5 - 0.3 * i) for i, p in enumerate(params)]
    batch = BatchPlant(params, options)
    rows = np.array(scalar)
    sequences = [_torques(500, 25.0, seed=i) for i in range(len(params))]
    slid = np.zeros(len(params), dtype=bool)
    for k in range(500):
        tau = np.array([seq[k] for seq in sequences])
        rows = batch.step(rows, tau, 0.01, 2)
        scalar = [pl.step(x, tuple(t), 0.01, 2) for pl, x, t in zip(plants, scalar, tau,
                                                                     strict=True)]
        ours = np.array([model.slip_state(x) for x in scalar])
        assert np.all(np.abs(rows - ours) <= 1e-12 * np.maximum(1.0, np.abs(ours)))
        slid |= np.any(ours[:, 7:] != 0.0, axis=1)
    assert slid.tolist() == [True, True, False, True, True]


def test_batch_step_takes_rolling_states_and_checks_shapes() -> None:
    batch = BatchPlant(P, SLIPPERY)
    rolling = np.array([_moving(), _moving(speed=0.0)])
    out = batch.step(rolling, (30.0, 30.0), 0.01)
    assert out.shape == (2, 10) and (out[:, 7] < 0.0).all()
    assert np.array_equal(batch.step(np.column_stack([rolling, np.zeros((2, 3))]),
                                     (30.0, 30.0), 0.01), out)
    with pytest.raises(ValueError, match=r'\(N, 10\)'):
        batch.step(np.zeros((2, 8)), (0.0, 0.0), 0.01)
    with pytest.raises(ValueError, match='10 rows'):
        batch.advance(rolling.T.copy(), np.zeros(2), np.zeros(2), 0.01)


# --- what an engine reports ----------------------------------------------------------------

def test_engine_reports_the_wheels_and_the_chassis_apart() -> None:
    """Joint states carry the wheels' own rates, odometry the chassis twist (with its lateral
    speed): they differ while the wheels slide, and agree while they roll."""
    engine = NativeEngine(P, SLIPPERY, substeps=2)
    engine.reset(0.0, 0.0, 0.0, speed=2.0)
    assert len(engine.state) == 10
    engine.step(20.0, -20.0, 0.01)                  # spin on the spot at 2 m/s: slides
    obs = engine.observe()
    wheel_v = model.forward_speed(*obs.wheel_velocity, P)
    wheel_w = model.yaw_rate(*obs.wheel_velocity, P)
    v, v_lat, w = model.chassis_twist(engine.state, P)
    assert (obs.v, obs.v_lat, obs.w) == (v, v_lat, w)
    assert abs(wheel_w - obs.w) > 1.0 and abs(wheel_v - obs.v) < 0.5
    gripping = NativeEngine(P, PlantOptions(slip=True, mu=1e6))
    gripping.reset(0.0, 0.0, 0.0, speed=2.0)
    gripping.step(1.0, -1.0, 0.01)
    obs = gripping.observe()
    assert obs.v_lat == 0.0 and obs.v == pytest.approx(model.forward_speed(
        *obs.wheel_velocity, P), rel=1e-15)


def test_engine_switches_the_layout_with_the_option() -> None:
    engine = NativeEngine(P, PlantOptions())
    engine.reset(1.0, 2.0, 0.3, speed=1.0)
    engine.set_options(SLIPPERY)
    assert len(engine.state) == 10 and engine.state[7:] == (0.0, 0.0, 0.0)
    engine.step(40.0, 40.0, 0.01)
    assert engine.state[7] < 0.0
    wheels = engine.state[5:7]
    engine.set_options(PlantOptions())
    assert engine.state[5:7] == wheels and len(engine.state) == 7   # rolls at its wheel rates
    engine.set_options(SLIPPERY)
    engine.set_state((*engine.state[:7], 0.1, -0.1, 0.2))
    assert engine.state[7:] == (0.1, -0.1, 0.2)
    with pytest.raises(ValueError, match='entries'):
        engine.set_state((0.0,) * 8)


def test_engine_divergence_puts_a_sliding_robot_at_rest() -> None:
    engine = NativeEngine(P, SLIPPERY)
    engine.reset(1.0, 2.0, 0.0, speed=1.0)
    engine.step(30.0, 30.0, 0.01)
    pose = engine.state[:5]
    engine.set_state((*pose, 1e200, 1e200, 0.0, 0.0, 0.0))
    assert not engine.step(1e300, 1e300, 0.01)
    assert engine.state == (*pose, 0.0, 0.0, 0.0, 0.0, 0.0)
