"""Integration of the reduced dynamics (eq. 12): invariants, energy, symmetry, RK4 order, batch.

Runs use "random-ish" torques: a fixed seeded sequence, held over each control period.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import FrozenInstanceError

import numpy as np
import pytest

from dpf_sim import model
from dpf_sim.integrate import BatchPlant, Plant
from dpf_sim.noise import Measurement, MeasurementNoise, NoiseOptions
from dpf_sim.params import PlantOptions, RobotParams

PAPER = RobotParams()
PERIOD = 0.01


def _torques(count: int, seed: int = 11, scale: float = 3.0) -> list[tuple[float, float]]:
    """A seeded piecewise-constant torque sequence (N m), changing every 10 periods."""
    rng = np.random.default_rng(seed)
    levels = rng.uniform(-scale, scale, (count // 10 + 1, 2))
    return [(float(levels[k // 10, 0]), float(levels[k // 10, 1])) for k in range(count)]


def _run(plant: Plant, x0: tuple[float, ...], torques: list[tuple[float, float]],
         period: float = PERIOD, substeps: int = 2) -> list[tuple[float, ...]]:
    states = [tuple(x0)]
    for tau in torques:
        states.append(plant.step(states[-1], tau, period, substeps))
    return states



# --- constraints along a run ----------------------------------------------------------------

@pytest.mark.parametrize('p', [PAPER, RobotParams(d=0.0), RobotParams(d=-0.2, b=0.4, r=0.1)])
def test_constraints_hold_along_a_run(p: RobotParams) -> None:
    """``|A(q) q'| < 1e-12`` (eq. 4) with ``q'`` from the integrator's derivative, and the
    holonomic relation ``phi - phi0 = c (dtheta_r - dtheta_l)`` at every step."""
    plant = Plant(p)
    x0 = model.state_from_pose(0.5, -1.0, 0.3, p, speed=0.5, yaw_rate=0.2)
    x0 = (*x0[:3], 1.0, -2.0, *x0[5:])  # non-zero initial wheel angles
    states = _run(plant, x0, _torques(300))
    assert max(abs(s[5]) + abs(s[6]) for s in states) > 5.0  # the run does go somewhere
    assert abs(states[-1][2] - x0[2]) > 0.5
    for x in states:
        q = np.array(x[:5])
        q_dot = np.array(plant.derivative(x, 0.0, 0.0)[:5])
        assert np.isfinite(q_dot).all()
        assert np.abs(model.A(q, p) @ q_dot).max() < 1e-12
        assert np.allclose(q_dot, model.S(q, p) @ np.array(x[5:]), rtol=0.0, atol=1e-13)
        holonomic = (x[2] - x0[2]) - p.c * ((x[3] - x0[3]) - (x[4] - x0[4]))
        assert abs(holonomic) < 1e-11


# --- energy ---------------------------------------------------------------------------------

def _fine_run(plant: Plant, x0: tuple[float, ...], torques: list[tuple[float, float]],
              fine: int) -> tuple[list[tuple[float, ...]], float, float]:
    """Integrate with ``fine`` RK4 steps per period; Simpson quadrature of the power.

    Returns the states at the period boundaries, the work of the (saturated) torques
    ``int tau . nu dt`` and the friction dissipation ``int f |nu|^2 dt``.
    """
    h = PERIOD / fine
    f = plant.options.wheel_friction
    x = tuple(x0)
    boundaries = [x]
    work = dissipation = 0.0
    for tau in torques:
        tau_r, tau_l = plant.saturate(*tau)
        nus = [(x[5], x[6])]
        for _ in range(fine):
            x = plant.step(x, (tau_r, tau_l), h, 1)
            nus.append((x[5], x[6]))
        weights = [1.0] + [4.0 if i % 2 else 2.0 for i in range(1, fine)] + [1.0]
        power = [tau_r * a + tau_l * b for a, b in nus]
        loss = [f * (a * a + b * b) for a, b in nus]
        work += h / 3.0 * sum(w * pw for w, pw in zip(weights, power, strict=True))
        dissipation += h / 3.0 * sum(w * ls for w, ls in zip(weights, loss, strict=True))
        boundaries.append(x)
    return boundaries, work, dissipation


def test_energy_change_equals_work_of_torques() -> None:
    """``T(t) - T(0) = int tau . nu dt``: the bias ``C`` does no work (eq. 12)."""
    p = PAPER
    plant = Plant(p)
    x0 = model.state_from_pose(0.0, 0.0, 0.0, p, speed=0.3, yaw_rate=0.5)
    torques = _torques(200, seed=5)
    states, work, _ = _fine_run(plant, x0, torques, fine=8)
    t0, t1 = model.kinetic_energy(x0, p), model.kinetic_energy(states[-1], p)
    assert abs(work) > 1.0  # the torques do substantial work
    assert abs((t1 - t0) - work) < 1e-9 * max(1.0, abs(work))
    # The work also equals tau . (theta(t+T) - theta(t)) summed over periods.
    exact = sum(tr * (b[3] - a[3]) + tl * (b[4] - a[4])
                for (tr, tl), a, b in zip(torques, states, states[1:], strict=False))
    assert work == pytest.approx(exact, rel=1e-10)


def test_energy_check_detects_a_wrong_bias() -> None:
    """A plant whose bias term does work breaks the energy balance (the check can fail)."""

    class WrongBias(Plant):
        def derivative(self, x, tau_r, tau_l):  # type: ignore[override]
            dx = list(super().derivative(x, tau_r, tau_l))
            dx[5] += 0.05 * x[5] * x[6]  # spurious, does work
            return tuple(dx)  # type: ignore[return-value]

    p = PAPER
    plant = WrongBias(p)
    x0 = model.state_from_pose(0.0, 0.0, 0.0, p, speed=0.3, yaw_rate=0.5)
    states, work, _ = _fine_run(plant, x0, _torques(200, seed=5), fine=8)
    change = model.kinetic_energy(states[-1], p) - model.kinetic_energy(x0, p)
    assert abs(change - work) > 1e-3


def test_energy_with_friction_decreases_by_dissipation() -> None:
    p = PAPER
    friction = 0.4
    plant = Plant(p, PlantOptions(wheel_friction=friction))
    x0 = model.state_from_pose(0.0, 0.0, 0.0, p, speed=1.5, yaw_rate=0.8)
    # Coasting: the energy decreases monotonically by exactly the dissipation.
    states, work, dissipation = _fine_run(plant, x0, [(0.0, 0.0)] * 200, fine=8)
    energies = [model.kinetic_energy(x, p) for x in states]
    assert work == 0.0
    assert all(b < a for a, b in itertools.pairwise(energies))
    assert dissipation > 0.1 * energies[0]
    assert abs((energies[-1] - energies[0]) + dissipation) < 1e-9 * energies[0]
    # Driven with friction: T1 - T0 = W - D.
    states, work, dissipation = _fine_run(plant, x0, _torques(200, seed=8), fine=8)
    change = model.kinetic_energy(states[-1], p) - model.kinetic_energy(x0, p)
    assert dissipation > 0.1
    assert abs(change - (work - dissipation)) < 1e-9 * max(1.0, abs(work))


# --- symmetric motions ----------------------------------------------------------------------

def test_equal_torques_from_rest_drive_a_straight_line() -> None:
    p = PAPER
    plant = Plant(p)
    yaw0 = 0.7
    x0 = model.state_from_pose(1.0, 2.0, yaw0, p)
    tau = 1.5
    states = _run(plant, x0, [(tau, tau)] * 200, substeps=1)
    heading = np.array([math.cos(yaw0), math.sin(yaw0)])
    normal = np.array([-heading[1], heading[0]])
    for x in states:
        xo, yo, yaw = model.base_pose(x, p)
        offset = np.array([xo - 1.0, yo - 2.0])
        assert yaw == yaw0
        assert abs(offset @ normal) < 1e-12
    # v' = r tau / (H11 + H12) from rest: distance a t^2 / 2 (exact for RK4).
    h11, h12 = model.reduced_inertia(p)
    accel = p.r * tau / (h11 + h12)
    t = 200 * PERIOD
    xo, yo, _ = model.base_pose(states[-1], p)
    assert np.array([xo - 1.0, yo - 2.0]) @ heading == pytest.approx(0.5 * accel * t * t,
                                                                      rel=1e-12)
    assert model.forward_speed(states[-1][5], states[-1][6], p) == pytest.approx(accel * t,
                                                                                 rel=1e-12)


def test_opposite_torques_spin_about_P_o_when_d_is_zero() -> None:
    p = RobotParams(d=0.0)
    plant = Plant(p)
    x0 = model.state_from_pose(-1.0, 0.5, 0.2, p)
    states = _run(plant, x0, [(1.0, -1.0)] * 200, substeps=1)
    for x in states:
        xo, yo, _ = model.base_pose(x, p)
        assert math.hypot(xo + 1.0, yo - 0.5) < 1e-12
        assert abs(model.forward_speed(x[5], x[6], p)) < 1e-12
    assert states[-1][2] - x0[2] > 1.0  # right torque positive: counter-clockwise
    # The yaw rate grows linearly: w' = 2 c tau / (H11 - H12).
    h11, h12 = model.reduced_inertia(p)
    w = model.yaw_rate(states[-1][5], states[-1][6], p)
    assert w == pytest.approx(2.0 * p.c / (h11 - h12) * 200 * PERIOD, rel=1e-12)


def test_opposite_torques_move_P_o_forward_when_d_is_positive() -> None:
    """With the centre of mass ahead of the axle, spinning pulls ``P_o`` forward:
    ``m v' = m_c d w^2`` (so the d = 0 test above is discriminating)."""
    p = PAPER
    plant = Plant(p)
    x0 = model.state_from_pose(0.0, 0.0, 0.0, p)
    states = _run(plant, x0, [(1.0, -1.0)] * 200, substeps=1)
    v = [model.forward_speed(x[5], x[6], p) for x in states]
    assert v[-1] > 1e-3
    assert all(b >= a for a, b in itertools.pairwise(v))


# --- convergence order ----------------------------------------------------------------------

def test_rk4_converges_with_order_four() -> None:
    """Error against a fine reference drops ~16x per halving of the step."""
    p = PAPER
    plant = Plant(p)
    x0 = model.state_from_pose(0.0, 0.0, 0.3, p, speed=1.0, yaw_rate=2.0)
    torques = _torques(10, seed=3, scale=20.0)
    period = 0.1

    def final(substeps: int) -> np.ndarray:
        return np.array(_run(plant, x0, torques, period, substeps)[-1])

    reference = final(256)
    errors = [np.abs(final(n) - reference).max() for n in (1, 2, 4, 8)]
    assert errors[-1] > 1e-12  # above round-off, so the ratios are meaningful
    orders = [math.log2(a / b) for a, b in itertools.pairwise(errors)]
    for order in orders:
        assert 3.5 < order < 4.5, (errors, orders)


# --- saturation -----------------------------------------------------------------------------

def test_saturation_clips_torques() -> None:
    plant = Plant(PAPER, PlantOptions(torque_limit=2.0))
    assert plant.saturate(5.0, -7.0) == (2.0, -2.0)
    assert plant.saturate(1.5, -0.5) == (1.5, -0.5)
    x0 = model.state_from_pose(0.0, 0.0, 0.0, PAPER, speed=0.2)
    assert plant.step(x0, (5.0, -7.0), PERIOD, 2) == plant.step(x0, (2.0, -2.0), PERIOD, 2)
    assert plant.step(x0, (5.0, -7.0), PERIOD, 2) != Plant(PAPER).step(x0, (5.0, -7.0),
                                                                       PERIOD, 2)
    assert Plant(PAPER).saturate(1e6, -1e6) == (1e6, -1e6)


# --- batch ----------------------------------------------------------------------------------

def _batch_params() -> list[RobotParams]:
    return [
        PAPER,
        PAPER.with_mass_factors(2.0, 2.0),
        PAPER.with_mass_factors(0.5, 1.0),
        RobotParams(d=0.0),
        RobotParams(b=0.4, d=-0.2, m_c=12.0, m_w=3.0, I_c=2.0, I_w=0.03, I_m=0.02, r=0.11),
    ]


@pytest.mark.parametrize('options', [PlantOptions(),
                                     PlantOptions(torque_limit=2.0, wheel_friction=0.2)])
def test_batch_equals_plant_row_by_row(options: PlantOptions) -> None:
    params = _batch_params()
    rng = np.random.default_rng(21)
    x = np.array([model.state_from_pose(*rng.uniform(-2, 2, 3), p, speed=rng.uniform(-1, 1),
                                        yaw_rate=rng.uniform(-1, 1)) for p in params])
    batch = BatchPlant(params, options)
    plants = [Plant(p, options) for p in params]
    singles = [tuple(row) for row in x]
    for k in range(60):
        tau = rng.uniform(-4.0, 4.0, (len(params), 2))  # beyond the 2 N m limit sometimes
        x = batch.step(x, tau, PERIOD, 2)
        singles = [pl.step(s, tuple(t), PERIOD, 2)
                   for pl, s, t in zip(plants, singles, tau, strict=True)]
        assert np.allclose(x, np.array(singles), rtol=1e-12, atol=1e-12), k
    # Per-robot params matter: the rows really differ from a single-params batch.
    same = BatchPlant(PAPER, options).step(x, np.ones((len(params), 2)), PERIOD, 2)
    mixed = batch.step(x, np.ones((len(params), 2)), PERIOD, 2)
    assert np.abs(same[1:] - mixed[1:]).max() > 1e-6
    assert np.allclose(same[0], mixed[0], rtol=1e-13, atol=1e-13)


def test_batch_with_one_params_broadcasts_torque() -> None:
    batch = BatchPlant(PAPER, PlantOptions(torque_limit=1.0))
    plant = Plant(PAPER, PlantOptions(torque_limit=1.0))
    x0 = np.array([model.state_from_pose(float(i), 0.0, 0.1 * i, PAPER) for i in range(4)])
    out = batch.step(x0, np.array([3.0, -0.5]), PERIOD, 3)  # one torque for all rows
    for row, start in zip(out, x0, strict=True):
        assert np.allclose(row, plant.step(tuple(start), (3.0, -0.5), PERIOD, 3), rtol=1e-13,
                           atol=1e-13)
    assert np.array_equal(x0[:, 3:], np.zeros((4, 4)))  # input not modified in place


def test_batch_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError):
        BatchPlant([])
    with pytest.raises(ValueError, match='shape'):
        BatchPlant(PAPER).step(np.zeros(7), np.zeros(2), PERIOD)
    with pytest.raises(ValueError, match='expected 2'):
        BatchPlant([PAPER, PAPER]).step(np.zeros((3, 7)), np.zeros((3, 2)), PERIOD)


# --- measurement noise ----------------------------------------------------------------------

def _measurement() -> Measurement:
    return Measurement(x=1.0, y=2.0, yaw=0.3, linear=0.5, angular=-0.1,
                       wheel_position=(3.0, 4.0), wheel_velocity=(5.0, 6.0))


def test_noise_reproducible_for_a_seed() -> None:
    options = NoiseOptions(position=0.1, yaw=0.01, linear=0.05, angular=0.02,
                           wheel_position=0.001, wheel_velocity=0.01, seed=42)
    a, b = MeasurementNoise(options), MeasurementNoise(options)
    first = [a.apply(_measurement()) for _ in range(5)]
    assert first == [b.apply(_measurement()) for _ in range(5)]
    other = MeasurementNoise(NoiseOptions(position=0.1, seed=43)).apply(_measurement())
    assert other.x != first[0].x
    assert first[0] != first[1]  # fresh noise each call
    assert first[0] != _measurement()


def test_noise_does_not_touch_input_and_has_the_configured_std() -> None:
    m = _measurement()
    noise = MeasurementNoise(NoiseOptions(position=0.2, wheel_velocity=0.5, seed=1))
    samples = [noise.apply(m) for _ in range(4000)]
    assert m == _measurement()
    with pytest.raises(FrozenInstanceError):
        m.x = 0.0  # type: ignore[misc]
    xs = np.array([s.x for s in samples])
    assert np.std(xs) == pytest.approx(0.2, rel=0.1)
    assert np.mean(xs) == pytest.approx(1.0, abs=0.02)
    assert np.std([s.wheel_velocity[1] for s in samples]) == pytest.approx(0.5, rel=0.1)
    assert all(s.yaw == m.yaw and s.linear == m.linear for s in samples)  # std 0: unchanged


def test_noise_off_is_identity_and_options_validate() -> None:
    m = _measurement()
    assert MeasurementNoise(NoiseOptions()).apply(m) is m
    assert not NoiseOptions().enabled
    assert NoiseOptions(yaw=0.1).enabled
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match='position'):
            NoiseOptions(position=bad)



# --- Coulomb friction, payload, command delay -----------------------------------------------

def test_energy_balance_with_coulomb_friction_and_payload() -> None:
    """``T1 - T0 = W - D`` with ``D = int -(friction torque) . nu dt`` (viscous and dry), the
    kinetic energy of the plant with its payload."""
    p = PAPER
    options = PlantOptions(wheel_friction=0.3, coulomb_friction=0.9, coulomb_speed=0.05,
                           payload_mass=12.0, payload_x=0.3, payload_y=-0.2,
                           payload_inertia=0.5)
    plant = Plant(p, options)
    x = model.state_from_pose(0.0, 0.0, 0.0, p, speed=0.8, yaw_rate=0.6)
    t0 = model.kinetic_energy(x, p, options)
    fine = 8
    h = PERIOD / fine
    work = dissipation = 0.0
    weights = [1.0] + [4.0 if i % 2 else 2.0 for i in range(1, fine)] + [1.0]
    for tau in _torques(300, seed=3, scale=6.0):
        nus = [(x[5], x[6])]
        for _ in range(fine):
            x = plant.step(x, tau, h, 1)
            nus.append((x[5], x[6]))
        power = [tau[0] * a + tau[1] * b for a, b in nus]
        loss = [-(fa * a + fb * b) for (a, b), (fa, fb) in
                zip(nus, (plant.friction_torque(a, b) for a, b in nus), strict=True)]
        work += h / 3.0 * sum(w * pw for w, pw in zip(weights, power, strict=True))
        dissipation += h / 3.0 * sum(w * ls for w, ls in zip(weights, loss, strict=True))
    change = model.kinetic_energy(x, p, options) - t0
    assert dissipation > 1.0 and abs(work) > 1.0
    assert abs(change - (work - dissipation)) < 1e-6 * max(1.0, abs(work))
    # the wrong energy (without the payload) does not balance
    wrong = model.kinetic_energy(x, p) - model.kinetic_energy(
        model.state_from_pose(0.0, 0.0, 0.0, p, speed=0.8, yaw_rate=0.6), p)
    assert abs(wrong - (work - dissipation)) > 1e-2


def test_constraints_hold_with_payload_and_coulomb() -> None:
    p = PAPER
    plant = Plant(p, PlantOptions(coulomb_friction=1.0, payload_mass=15.0, payload_y=0.3))
    states = _run(plant, model.state_from_pose(0.0, 0.0, 0.2, p, speed=0.5), _torques(300))
    for x in states:
        q, q_dot = np.array(x[:5]), model.S(np.array(x[:5]), p) @ np.array(x[5:])
        assert np.abs(model.A(q, p) @ q_dot).max() < 1e-12


def test_payload_can_be_set_while_moving() -> None:
    plant = Plant(PAPER)
    x = model.state_from_pose(0.0, 0.0, 0.0, PAPER, speed=1.0)
    a_free = plant.derivative(x, 2.0, 2.0)[5]
    plant.set_options(PlantOptions(payload_mass=16.0))
    a_loaded = plant.derivative(x, 2.0, 2.0)[5]
    assert 0.0 < a_loaded < 0.7 * a_free


@pytest.mark.parametrize('options', [
    PlantOptions(coulomb_friction=0.7, wheel_friction=0.1, torque_limit=3.0),
    PlantOptions(payload_mass=9.0, payload_x=0.2, payload_y=0.15, payload_inertia=0.4,
                 wheel_friction=0.25, coulomb_friction=0.5),
])
def test_batch_equals_plant_with_new_effects(options: PlantOptions) -> None:
    params = _batch_params()
    rng = np.random.default_rng(4)
    x = np.array([model.state_from_pose(*rng.uniform(-2, 2, 3), p, speed=rng.uniform(-1, 1),
                                        yaw_rate=rng.uniform(-1, 1)) for p in params])
    # one robot of each batch gets no effects at all: per-robot options
    olist = [options] * (len(params) - 1) + [PlantOptions()]
    batch = BatchPlant(params, olist)
    plants = [Plant(p, o) for p, o in zip(params, olist, strict=True)]
    singles = [tuple(row) for row in x]
    for k in range(80):
        if k == 40:  # a step change of the plant while moving
            olist = [PlantOptions(payload_mass=20.0, payload_y=-0.1), *olist[1:]]
            batch.set_options(olist)
            plants[0].set_options(olist[0])
        tau = rng.uniform(-4.0, 4.0, (len(params), 2))
        x = batch.step(x, tau, PERIOD, 2)
        singles = [pl.step(s, tuple(t), PERIOD, 2)
                   for pl, s, t in zip(plants, singles, tau, strict=True)]
        assert np.allclose(x, np.array(singles), rtol=1e-11, atol=1e-11), k
    d_batch = batch.derivative(x, np.ones((len(params), 2)))
    d_single = [pl.derivative(tuple(s), 1.0, 1.0) for pl, s in zip(plants, x, strict=True)]
    assert np.allclose(d_batch, np.array(d_single), rtol=1e-12, atol=1e-12)


def test_command_delay_line() -> None:
    from dpf_sim.params import CommandDelay
    line = CommandDelay(2)
    assert [line.push((float(i), -float(i))) for i in range(1, 5)] == [
        (0.0, 0.0), (0.0, 0.0), (1.0, -1.0), (2.0, -2.0)]
    line.resize(1)
    assert line.push((9.0, 9.0)) == (4.0, -4.0)
    line.clear()
    assert line.push((1.0, 1.0)) == (0.0, 0.0)
    assert CommandDelay(0).push((3.0, 1.0)) == (3.0, 1.0)
