"""The model of sections 2.1-2.2: paper matrices, closed forms, Lagrange's equations, params.

The reduced dynamics used by the simulator (closed forms in ``dpf_sim.model`` and
``Plant.derivative``) are checked against an independent solve of the constrained Lagrange
equations (6)-(11) with multipliers, and the paper's matrices against the printed equations.
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest

from dpf_sim import model
from dpf_sim.integrate import Plant
from dpf_sim.params import PlantOptions, RobotParams

PAPER = RobotParams()
# Parameter sets that break coincidences of the paper's values (d = 0, d < 0, heavy wheels).
PARAM_SETS = [
    PAPER,
    RobotParams(d=0.0),
    RobotParams(b=0.4, d=-0.2, m_c=12.0, m_w=3.0, I_c=2.0, I_w=0.03, I_m=0.02, r=0.11),
    PAPER.with_mass_factors(2.0, 2.0),
]


def _random_states(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """States with arbitrary pose, wheel angles and wheel rates up to ~10 rad/s."""
    states = []
    for _ in range(count):
        x = np.empty(7)
        x[:2] = rng.uniform(-5.0, 5.0, 2)
        x[2] = rng.uniform(-math.pi, math.pi)
        x[3:5] = rng.uniform(-20.0, 20.0, 2)
        x[5:7] = rng.uniform(-10.0, 10.0, 2)
        states.append(x)
    return states


def _A_dot(q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """``dA/dt = dA/dphi * phi'`` of eq. (5), written out independently of the model module."""
    s, co = math.sin(q[2]), math.cos(q[2])
    dA = np.array([
        [-co, -s, 0.0, 0.0, 0.0],
        [s, -co, 0.0, 0.0, 0.0],
        [s, -co, 0.0, 0.0, 0.0],
    ])
    return dA * q_dot[2]


def _lagrange_accelerations(
    q: np.ndarray, q_dot: np.ndarray, tau: np.ndarray, p: RobotParams
) -> tuple[np.ndarray, np.ndarray]:
    """Solve eq. (11) with the constraints differentiated once, as one linear system.

    ``M q'' + A^T lambda = E tau - V`` and ``A q'' = -A' q'``; returns ``(q'', lambda)``.
    """
    Mq, Aq = model.M(q, p), model.A(q, p)
    kkt = np.zeros((8, 8))
    kkt[:5, :5] = Mq
    kkt[:5, 5:] = Aq.T
    kkt[5:, :5] = Aq
    rhs = np.concatenate([model.E @ tau - model.V(q, q_dot, p), -_A_dot(q, q_dot) @ q_dot])
    sol = np.linalg.solve(kkt, rhs)
    return sol[:5], sol[5:]


# --- constraints and the null space ---------------------------------------------------------

@pytest.mark.parametrize('p', PARAM_SETS)
def test_S_spans_null_space_of_A(p: RobotParams) -> None:
    for x in _random_states(np.random.default_rng(1), 20):
        q = x[:5]
        assert np.abs(model.A(q, p) @ model.S(q, p)).max() < 1e-14
        assert np.linalg.matrix_rank(model.S(q, p)) == 2
        assert np.allclose(model.S(q, p).T @ model.E, np.eye(2), atol=0.0)


@pytest.mark.parametrize('p', PARAM_SETS)
def test_S_dot_is_time_derivative_of_S(p: RobotParams) -> None:
    """``S'`` against a central difference of ``S(q(t))`` along ``q' = S nu``."""
    for x in _random_states(np.random.default_rng(2), 10):
        q, nu = x[:5], x[5:]
        q_dot = model.S(q, p) @ nu
        h = 1e-6
        numeric = (model.S(q + h * q_dot, p) - model.S(q - h * q_dot, p)) / (2.0 * h)
        assert np.allclose(model.S_dot(q, nu, p), numeric, rtol=0.0, atol=1e-8)


def test_constraint_rows_are_equations_1_to_3() -> None:
    """Eqs. (1)-(3) evaluated by hand for a velocity that satisfies them."""
    p = PAPER
    q = np.array([1.0, -2.0, 0.7, 0.0, 0.0])
    nu = np.array([3.0, -1.0])
    xd, yd, phid, thr, thl = model.S(q, p) @ nu
    s, co = math.sin(q[2]), math.cos(q[2])
    assert abs(yd * co - xd * s - phid * p.d) < 1e-14  # eq. (1)
    assert abs(xd * co + yd * s + p.b * phid - p.r * thr) < 1e-14  # eq. (2)
    assert abs(xd * co + yd * s - p.b * phid - p.r * thl) < 1e-14  # eq. (3)
    assert (thr, thl) == (3.0, -1.0)  # nu = (theta_r', theta_l'), PAPER_NOTES slip 1
    assert phid > 0.0  # right wheel faster turns counter-clockwise


# --- M and V against the printed equations (6)-(10) -----------------------------------------

def test_M_and_V_reproduce_equations_6_to_10() -> None:
    """``M q'' + V - E tau + A^T lambda`` row by row equals the printed eqs. (6)-(10).

    Eqs. (9)-(10) with the wheel spin inertia ``I_w`` (PAPER_NOTES slip 2).
    """
    rng = np.random.default_rng(3)
    p = RobotParams(m_w=1.7, I_w=0.011, I_m=0.004)
    for _ in range(10):
        q = rng.uniform(-3.0, 3.0, 5)
        q_dot = rng.uniform(-2.0, 2.0, 5)
        q_dd = rng.uniform(-2.0, 2.0, 5)
        lam = rng.uniform(-5.0, 5.0, 3)
        tau = rng.uniform(-5.0, 5.0, 2)
        lhs = model.M(q, p) @ q_dd + model.V(q, q_dot, p) - model.E @ tau + model.A(q, p).T @ lam
        xdd, ydd, phdd, thrdd, thldd = q_dd
        phd = q_dot[2]
        s, co = math.sin(q[2]), math.cos(q[2])
        k = 2.0 * p.m_w * p.d
        printed = np.array([
            p.m * xdd + k * (phdd * s + phd**2 * co) - lam[0] * s - (lam[1] + lam[2]) * co,
            p.m * ydd - k * (phdd * co - phd**2 * s) + lam[0] * co - (lam[1] + lam[2]) * s,
            k * (xdd * s - ydd * co) + p.I * phdd - p.d * lam[0] + p.b * (lam[2] - lam[1]),
            p.I_w * thrdd + lam[1] * p.r - tau[0],
            p.I_w * thldd + lam[2] * p.r - tau[1],
        ])
        assert np.allclose(lhs, printed, rtol=1e-13, atol=1e-12)


def test_kinetic_energy_is_quadratic_form_of_M() -> None:
    """``T = 1/2 q'^T M q'`` equals the closed form ``1/2 nu^T H nu`` and a direct sum over
    the bodies (platform at ``P_c``, wheels at ``P_o +- b`` lateral)."""
    for p in PARAM_SETS:
        for x in _random_states(np.random.default_rng(4), 10):
            q, nu = x[:5], x[5:]
            q_dot = model.S(q, p) @ nu
            t_matrix = 0.5 * q_dot @ model.M(q, p) @ q_dot
            assert model.kinetic_energy(x, p) == pytest.approx(t_matrix, rel=1e-12, abs=1e-12)
            # Body by body: platform, two wheels (translation, spin, yaw about a diameter).
            v = model.forward_speed(nu[0], nu[1], p)
            w = model.yaw_rate(nu[0], nu[1], p)
            t_bodies = (
                0.5 * p.m_c * (v**2 + (p.d * w) ** 2) + 0.5 * p.I_c * w**2
                + 0.5 * p.m_w * ((v + p.b * w) ** 2 + (v - p.b * w) ** 2)
                + p.I_m * w**2 + 0.5 * p.I_w * (nu[0] ** 2 + nu[1] ** 2)
            )
            assert t_bodies == pytest.approx(t_matrix, rel=1e-12, abs=1e-12)


# --- closed forms vs the paper's matrices ---------------------------------------------------

@pytest.mark.parametrize('p', PARAM_SETS)
def test_reduced_inertia_is_STMS(p: RobotParams) -> None:
    h11, h12 = model.reduced_inertia(p)
    closed = np.array([[h11, h12], [h12, h11]])
    for x in _random_states(np.random.default_rng(5), 10):
        q = x[:5]
        Sq = model.S(q, p)
        assert np.allclose(Sq.T @ model.M(q, p) @ Sq, closed, rtol=1e-13, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(closed) > 0.0)


@pytest.mark.parametrize('p', PARAM_SETS)
def test_reduced_bias_is_STMSdot_nu_plus_STV(p: RobotParams) -> None:
    for x in _random_states(np.random.default_rng(6), 20):
        q, nu = x[:5], x[5:]
        Sq = model.S(q, p)
        q_dot = Sq @ nu
        bias = Sq.T @ model.M(q, p) @ model.S_dot(q, nu, p) @ nu + Sq.T @ model.V(q, q_dot, p)
        closed = np.array(model.reduced_bias(nu[0], nu[1], p))
        scale = 1.0 + np.abs(bias).max()
        assert np.abs(closed - bias).max() < 1e-12 * scale
        # C does no work: nu . C == 0.
        assert abs(nu @ closed) < 1e-12 * scale * np.abs(nu).max()
        assert abs(nu @ bias) < 1e-12 * scale * np.abs(nu).max()


def test_reduced_bias_is_not_trivially_zero() -> None:
    """With ``d != 0`` and turning, the bias is non-zero (so the checks above mean something)."""
    c_r, c_l = model.reduced_bias(4.0, 1.0, PAPER)
    assert abs(c_r) > 1e-3 and abs(c_l) > 1e-3
    assert model.reduced_bias(4.0, 1.0, RobotParams(d=0.0)) == (0.0, 0.0)


def test_bias_torques_on_arrays_are_the_per_robot_values() -> None:
    """The one bias formula on arrays (the batch cores) gives each robot's float result, bit
    for bit, and with a payload it is ``reduced_bias_general`` (``s_x`` for ``m_c d``)."""
    rng = np.random.default_rng(8)
    nu = rng.uniform(-8.0, 8.0, (2, 50))
    p = PAPER
    v, w = model.forward_speed(nu[0], nu[1], p), model.yaw_rate(nu[0], nu[1], p)
    s_x = rng.uniform(0.0, 20.0, 50)
    c_r, c_l = model.bias_torques(s_x, 0.5 * p.r, p.c, v, w)
    opts = PlantOptions(payload_mass=10.0, payload_x=0.4)
    mp = model.mass_properties(p, opts)
    for i in range(50):
        assert (c_r[i], c_l[i]) == model.bias_torques(float(s_x[i]), 0.5 * p.r, p.c,
                                                      float(v[i]), float(w[i]))
        general = model.reduced_bias_general(nu[0, i], nu[1, i], mp, p)
        assert general == model.bias_torques(mp.s_x, 0.5 * p.r, p.c, v[i], w[i])
        assert mp.s_x != p.m_c * p.d and general != model.reduced_bias(nu[0, i], nu[1, i], p)


def test_speeds_and_wheel_rates_round_trip() -> None:
    p = PAPER
    for v, w in [(1.0, 0.0), (0.0, 1.0), (-0.7, 0.3), (2.0, -1.5)]:
        nu_r, nu_l = model.wheel_rates(v, w, p)
        assert model.forward_speed(nu_r, nu_l, p) == pytest.approx(v, abs=1e-14)
        assert model.yaw_rate(nu_r, nu_l, p) == pytest.approx(w, abs=1e-14)
        # v is the speed of P_o along the heading: P_o = P_c - d (cos phi, sin phi).
        q = np.array([0.3, 0.4, 0.9, 0.0, 0.0])
        xd, yd, phid, _, _ = model.S(q, p) @ np.array([nu_r, nu_l])
        vo = np.array([xd + p.d * math.sin(q[2]) * phid, yd - p.d * math.cos(q[2]) * phid])
        assert vo == pytest.approx(v * np.array([math.cos(q[2]), math.sin(q[2])]), abs=1e-14)
        assert phid == pytest.approx(w, abs=1e-14)


def test_state_from_pose_and_base_pose_round_trip() -> None:
    p = PAPER
    x = model.state_from_pose(1.0, -2.0, 2.5, p, speed=0.8, yaw_rate=-0.2)
    assert len(x) == model.STATE_SIZE == len(model.STATE_NAMES)
    assert model.base_pose(x, p) == pytest.approx((1.0, -2.0, 2.5), abs=1e-15)
    # P_c is d ahead of P_o.
    assert x[0] == pytest.approx(1.0 + 0.3 * math.cos(2.5))
    assert x[1] == pytest.approx(-2.0 + 0.3 * math.sin(2.5))
    assert model.forward_speed(x[5], x[6], p) == pytest.approx(0.8)
    assert model.yaw_rate(x[5], x[6], p) == pytest.approx(-0.2)


# --- reduced dynamics vs Lagrange's equations with multipliers ------------------------------

@pytest.mark.parametrize('p', PARAM_SETS)
@pytest.mark.parametrize('friction', [0.0, 0.3])
def test_plant_derivative_matches_lagrange_with_multipliers(p: RobotParams, friction: float
                                                            ) -> None:
    """``q'' = S' nu + S nu'`` from ``Plant.derivative`` equals the KKT solve of eq. (11).

    Friction enters as a wheel torque ``-f theta'``, i.e. the input ``tau - f nu``.
    """
    rng = np.random.default_rng(7)
    plant = Plant(p, PlantOptions(wheel_friction=friction))
    for x in _random_states(rng, 25):
        tau = rng.uniform(-10.0, 10.0, 2)
        q, nu = x[:5], x[5:]
        dx = np.array(plant.derivative(tuple(x), float(tau[0]), float(tau[1])))
        q_dot = model.S(q, p) @ nu
        assert np.allclose(dx[:5], q_dot, rtol=1e-14, atol=1e-14)
        q_dd_ref, lam = _lagrange_accelerations(q, q_dot, tau - friction * nu, p)
        q_dd = model.S_dot(q, nu, p) @ nu + model.S(q, p) @ dx[5:]
        scale = 1.0 + np.abs(q_dd_ref).max()
        assert np.abs(q_dd - q_dd_ref).max() < 1e-11 * scale
        # The accelerations keep the velocity in the constraint set: A q'' + A' q' = 0.
        assert np.abs(model.A(q, p) @ q_dd + _A_dot(q, q_dot) @ q_dot).max() < 1e-11 * scale
        assert np.all(np.isfinite(lam))


def test_lagrange_check_detects_a_wrong_model() -> None:
    """The KKT comparison above fails for a plant with the wrong inertia (it can fail)."""
    p_true, p_wrong = PAPER, PAPER.with_mass_factors(m_w=2.0)
    x = np.array([0.0, 0.0, 0.4, 0.0, 0.0, 3.0, 1.0])
    tau = np.array([1.0, -0.5])
    dx = np.array(Plant(p_wrong).derivative(tuple(x), 1.0, -0.5))
    q, nu = x[:5], x[5:]
    q_dd_ref, _ = _lagrange_accelerations(q, model.S(q, p_true) @ nu, tau, p_true)
    q_dd = model.S_dot(q, nu, p_true) @ nu + model.S(q, p_true) @ dx[5:]
    assert np.abs(q_dd - q_dd_ref).max() > 1e-4


# --- parameters -----------------------------------------------------------------------------

POSITIVE_FIELDS = [f.name for f in fields(RobotParams) if f.name != 'd']


def test_defaults_are_the_paper_values() -> None:
    p = RobotParams()
    assert (p.b, p.d, p.a, p.m_c, p.m_w) == (0.75, 0.30, 2.00, 30.0, 1.0)
    assert (p.I_c, p.I_w, p.I_m, p.r) == (15.625, 0.005, 0.0025, 0.15)
    assert p.m == 32.0
    inertia = p.I
    assert inertia == pytest.approx(15.625 + 2.0 * (0.09 + 0.5625) + 0.005)
    assert p.c == pytest.approx(0.1)
    assert p.I_o == pytest.approx(15.625 + 30.0 * 0.09 + 2.0 * 0.5625 + 0.005)


@pytest.mark.parametrize('name', POSITIVE_FIELDS)
@pytest.mark.parametrize('value', [0.0, -1.0])
def test_params_reject_non_positive(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=name):
        RobotParams(**{name: value})


@pytest.mark.parametrize('name', [f.name for f in fields(RobotParams)])
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf, 'abc', None])
def test_params_reject_non_finite_and_non_numbers(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        RobotParams(**{name: value})  # type: ignore[arg-type]


def test_params_accept_zero_and_negative_d_and_coerce_to_float() -> None:
    assert RobotParams(d=0.0).d == 0.0
    assert RobotParams(d=-0.1).d == -0.1
    p = RobotParams(m_c=30, b=1)  # ints from YAML
    assert isinstance(p.m_c, float) and isinstance(p.b, float)


def test_with_mass_factors() -> None:
    p = PAPER.with_mass_factors(m_c=2.0, m_w=3.0)
    assert (p.m_c, p.m_w) == (60.0, 3.0)
    assert p.to_dict() | {'m_c': 30.0, 'm_w': 1.0} == PAPER.to_dict()
    assert PAPER.with_mass_factors() == PAPER
    assert PAPER.m_c == 30.0  # frozen original untouched
    with pytest.raises(ValueError, match='m_c'):
        PAPER.with_mass_factors(m_c=0.0)
    with pytest.raises(ValueError, match='m_w'):
        PAPER.with_mass_factors(m_w=math.nan)


def test_from_mapping() -> None:
    assert RobotParams.from_mapping({'b': 0.5, 'r': 0.1}) == RobotParams(b=0.5, r=0.1)
    assert RobotParams.from_mapping(PAPER.to_dict()) == PAPER
    with pytest.raises(ValueError, match='mass'):
        RobotParams.from_mapping({'b': 0.5, 'mass': 3.0})
    with pytest.raises(ValueError, match='r'):
        RobotParams.from_mapping({'r': -0.1})


def test_plant_options_validation() -> None:
    assert PlantOptions().torque_limit == math.inf
    assert PlantOptions(torque_limit=2).torque_limit == 2.0
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match='torque_limit'):
            PlantOptions(torque_limit=bad)
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match='wheel_friction'):
            PlantOptions(wheel_friction=bad)


# --- a payload: the mass matrix from the bodies' positions, independently ------------------

PAYLOADS = [
    PlantOptions(payload_mass=15.0, payload_x=0.4, payload_y=0.0, payload_inertia=0.8),
    PlantOptions(payload_mass=10.0, payload_x=-0.2, payload_y=0.25, payload_inertia=0.3),
]


def _bodies_mass_matrix(phi: float, p: RobotParams, o: PlantOptions) -> np.ndarray:
    """``M(q)`` of ``q = (x_c, y_c, phi, theta_r, theta_l)`` from ``T = sum 1/2 m_i |p_i'|^2 +
    1/2 J phi'^2 + 1/2 I_w (theta_r'^2 + theta_l'^2)``, each body at ``P_c + R(phi) rho_i``."""
    bodies = [(p.m_c, (0.0, 0.0)), (p.m_w, (-p.d, p.b)), (p.m_w, (-p.d, -p.b)),
              (o.payload_mass, (o.payload_x - p.d, o.payload_y))]
    s, c = math.sin(phi), math.cos(phi)
    out = np.zeros((5, 5))
    for mass, (rx, ry) in bodies:
        jac = np.zeros((2, 5))
        jac[:, :2] = np.eye(2)
        jac[:, 2] = (-s * rx - c * ry, c * rx - s * ry)   # dR/dphi rho
        out += mass * jac.T @ jac
    out[2, 2] += p.I_c + 2.0 * p.I_m + o.payload_inertia
    out[3, 3] += p.I_w
    out[4, 4] += p.I_w
    return out


def _bodies_accelerations(q: np.ndarray, q_dot: np.ndarray, tau: np.ndarray, p: RobotParams,
                          o: PlantOptions) -> np.ndarray:
    """Lagrange's equations with multipliers for that ``M``: ``M q'' + M' q' - 1/2 d/dq
    (q'^T M q') + A^T lambda = E tau``, ``A q'' = -A' q'``; ``dM/dphi`` by central
    differences."""
    eps = 1e-6
    dM = (_bodies_mass_matrix(q[2] + eps, p, o) - _bodies_mass_matrix(q[2] - eps, p, o)) / (
        2.0 * eps)
    bias = dM @ q_dot * q_dot[2]
    bias[2] -= 0.5 * q_dot @ dM @ q_dot
    Aq = model.A(q, p)
    kkt = np.zeros((8, 8))
    kkt[:5, :5] = _bodies_mass_matrix(q[2], p, o)
    kkt[:5, 5:] = Aq.T
    kkt[5:, :5] = Aq
    rhs = np.concatenate([model.E @ tau - bias, -_A_dot(q, q_dot) @ q_dot])
    return np.linalg.solve(kkt, rhs)[:5]


def test_bodies_mass_matrix_without_payload_is_the_papers() -> None:
    for phi in (0.0, 0.7, -2.0):
        assert np.allclose(_bodies_mass_matrix(phi, PAPER, PlantOptions()),
                           model.M(np.array([0, 0, phi, 0, 0.0]), PAPER), atol=1e-12)


@pytest.mark.parametrize('options', PAYLOADS)
@pytest.mark.parametrize('p', PARAM_SETS[:3])
def test_payload_dynamics_match_lagrange_of_the_bodies(p: RobotParams, options: PlantOptions
                                                       ) -> None:
    """The plant with a payload (on and off the axis) equals the multiplier solve of the four
    bodies, and its ``H`` equals ``S^T M S`` of their mass matrix."""
    rng = np.random.default_rng(17)
    plant = Plant(p, options)
    mp = model.mass_properties(p, options)
    h11, h12, h22 = model.reduced_inertia_matrix(mp, p)
    for x in _random_states(rng, 15):
        q, nu = x[:5], x[5:]
        Sq = model.S(q, p)
        H = Sq.T @ _bodies_mass_matrix(q[2], p, options) @ Sq
        assert np.allclose(H, [[h11, h12], [h12, h22]], rtol=1e-12, atol=1e-12)
        tau = rng.uniform(-10.0, 10.0, 2)
        dx = np.array(plant.derivative(tuple(x), float(tau[0]), float(tau[1])))
        q_dd = model.S_dot(q, nu, p) @ nu + Sq @ dx[5:]
        q_dd_ref = _bodies_accelerations(q, Sq @ nu, tau, p, options)
        assert np.abs(q_dd - q_dd_ref).max() < 1e-6 * (1.0 + np.abs(q_dd_ref).max())
    # the check can fail: the plant without the payload is far from it
    x = np.array([0.0, 0.0, 0.4, 0.0, 0.0, 3.0, 1.0])
    q, nu = x[:5], x[5:]
    dx = np.array(Plant(p).derivative(tuple(x), 1.0, -0.5))
    q_dd = model.S_dot(q, nu, p) @ nu + model.S(q, p) @ dx[5:]
    ref = _bodies_accelerations(q, model.S(q, p) @ nu, np.array([1.0, -0.5]), p, options)
    assert np.abs(q_dd - ref).max() > 1e-3


def test_coulomb_friction_enters_as_a_smoothed_wheel_torque() -> None:
    options = PlantOptions(coulomb_friction=0.8, coulomb_speed=0.1, wheel_friction=0.2)
    plant = Plant(PAPER, options)
    x = (0.0, 0.0, 0.3, 0.0, 0.0, 2.0, -0.03)
    fr = (-0.2 * 2.0 - 0.8 * math.tanh(20.0), -0.2 * -0.03 - 0.8 * math.tanh(-0.3))
    assert plant.friction_torque(2.0, -0.03) == pytest.approx(fr, rel=1e-14)
    ref = Plant(PAPER).derivative(x, 1.0 + fr[0], -2.0 + fr[1])
    assert plant.derivative(x, 1.0, -2.0) == pytest.approx(ref, rel=1e-13, abs=1e-13)


def test_new_plant_options_validate() -> None:
    assert PlantOptions(command_delay=2.0).command_delay == 2
    for name, bad in (('coulomb_friction', -1.0), ('coulomb_speed', 0.0), ('payload_mass', -2.0),
                      ('payload_inertia', math.nan), ('payload_x', math.inf),
                      ('command_delay', -1), ('command_delay', 1.5), ('command_delay', True)):
        with pytest.raises(ValueError, match=name):
            PlantOptions(**{name: bad})
