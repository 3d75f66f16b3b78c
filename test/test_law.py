"""Decoupling matrices and drifts of the output types against finite differences and the paper."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_control.core.law import decoupling
from dpf_sim import model
from dpf_sim.integrate import Plant
from dpf_sim.params import RobotParams

P = RobotParams()
RNG = np.random.default_rng(7)


def random_state(rng: np.random.Generator = RNG) -> tuple[np.ndarray, np.ndarray]:
    q = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi),
                  rng.uniform(-3, 3), rng.uniform(-3, 3)])
    nu = rng.uniform(-8, 8, size=2)
    return q, nu


def kin(q: np.ndarray, nu: np.ndarray, L: float) -> decoupling.Kinematics:
    x_o, y_o, phi = model.base_pose(q, P)
    v, w = model.forward_speed(nu[0], nu[1], P), model.yaw_rate(nu[0], nu[1], P)
    return decoupling.kinematics(x_o, y_o, phi, v, w, P, L)


def p_l(q: np.ndarray, L: float) -> np.ndarray:
    """Eqs. (14)-(15)."""
    return np.array([q[0] + L * math.cos(q[2]), q[1] + L * math.sin(q[2])])


def jacobian_fd(h, q: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(5):
        dq = np.zeros(5)
        dq[i] = eps
        cols.append((np.atleast_1d(h(q + dq)) - np.atleast_1d(h(q - dq))) / (2 * eps))
    return np.array(cols).T


def second_derivative_along_motion(h, q: np.ndarray, nu: np.ndarray, dt: float = 1e-4) -> float:
    """d^2/dt^2 h(q(t)) at t = 0 for q' = S(q) nu with nu held (u = 0): the drift ``b``."""
    def flow(t: float) -> np.ndarray:
        # integrate q' = S(q) nu exactly enough with small RK4 steps
        y, n = q.copy(), 20
        hstep = t / n
        for _ in range(n):
            k1 = model.S(y, P) @ nu
            k2 = model.S(y + 0.5 * hstep * k1, P) @ nu
            k3 = model.S(y + 0.5 * hstep * k2, P) @ nu
            k4 = model.S(y + hstep * k3, P) @ nu
            y = y + hstep / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y
    return (np.atleast_1d(h(flow(dt))) - 2 * np.atleast_1d(h(q))
            + np.atleast_1d(h(flow(-dt)))) / dt**2


@pytest.mark.parametrize('L', [0.0, 0.4, -0.9])
def test_type_i_decoupling_matrix_is_jacobian_times_s(L: float) -> None:
    for _ in range(10):
        q, nu = random_state()
        phi_fd = jacobian_fd(lambda qq: p_l(qq, L), q) @ model.S(q, P)   # eq. (17)
        k = kin(q, nu, L)
        np.testing.assert_allclose(np.array(k.ju), phi_fd, atol=1e-8)
        # eqs. (19)-(22), with eq. (22) read as Phi_22 (PAPER_NOTES 4)
        c, b, e, ph = P.c, P.b, P.d + L, q[2]
        cs, sn = math.cos(ph), math.sin(ph)
        paper = [[c * (b * cs - e * sn), c * (b * cs + e * sn)],
                 [c * (b * sn + e * cs), c * (b * sn - e * cs)]]
        np.testing.assert_allclose(np.array(k.ju), paper, atol=1e-12)
        assert decoupling.det2(k.ju) == pytest.approx(decoupling.det_type_i(ph, P, L), rel=1e-10)
        assert decoupling.det_type_i(ph, P, L) == pytest.approx(-P.r**2 * (P.d + L) / (2 * P.b))


@pytest.mark.parametrize('L', [0.0, 0.4])
def test_type_i_drift_is_phi_dot_nu(L: float) -> None:
    for _ in range(5):
        q, nu = random_state()
        k = kin(q, nu, L)
        drift = second_derivative_along_motion(lambda qq: p_l(qq, L), q, nu)
        np.testing.assert_allclose(k.a0, drift, rtol=1e-4, atol=1e-4)
        # and the paper's form Phi' nu = dPhi/dphi * phi' * nu
        eps = 1e-6
        kp = kin(q + np.array([0, 0, eps, 0, 0]), nu, L)
        km = kin(q - np.array([0, 0, eps, 0, 0]), nu, L)
        dphi = (np.array(kp.ju) - np.array(km.ju)) / (2 * eps)
        phi_dot = P.c * (nu[0] - nu[1])
        np.testing.assert_allclose(k.a0, dphi @ nu * phi_dot, rtol=1e-6, atol=1e-6)


def test_type_ii_and_iii_determinants() -> None:
    for _ in range(10):
        q, nu = random_state()
        k = kin(q, nu, 0.0)
        phi2, _ = decoupling.type_ii(k, P)
        phi3, _ = decoupling.type_iii(k, P)
        assert decoupling.det2(phi2) == pytest.approx(decoupling.det_type_ii(q[2], P), abs=1e-12)
        assert decoupling.det2(phi3) == pytest.approx(decoupling.det_type_iii(q[2], P), abs=1e-12)
        # rows against finite differences of (x_l, phi) and (y_l, phi); the closed-form
        # determinants against the determinants of those independent Jacobians
        jac = jacobian_fd(lambda qq: np.array([p_l(qq, 0.0)[0], qq[2]]), q) @ model.S(q, P)
        np.testing.assert_allclose(np.array(phi2), jac, atol=1e-8)
        assert np.linalg.det(jac) == pytest.approx(decoupling.det_type_ii(q[2], P), abs=1e-7)
        jac = jacobian_fd(lambda qq: np.array([p_l(qq, 0.0)[1], qq[2]]), q) @ model.S(q, P)
        np.testing.assert_allclose(np.array(phi3), jac, atol=1e-8)
        assert np.linalg.det(jac) == pytest.approx(decoupling.det_type_iii(q[2], P), abs=1e-7)


def line_h(A: float, B: float, C: float, L: float):
    return lambda qq: (A * p_l(qq, L)[0] + B * p_l(qq, L)[1] + C) / math.hypot(A, B)  # eq. (30)


def circle_h(xf: float, yf: float, R: float, L: float):
    return lambda qq: math.hypot(*(p_l(qq, L) - [xf, yf])) - R  # eq. (27)


@pytest.mark.parametrize('L', [0.0, 0.5])
def test_type_iv_line_against_finite_differences_and_paper(L: float) -> None:
    A, B, C = -1.0, 1.0, 0.3
    h = line_h(A, B, C, L)
    grad = (A / math.hypot(A, B), B / math.hypot(A, B))
    for _ in range(8):
        q, nu = random_state()
        k = kin(q, nu, L)
        phi_m, b, h_dot = decoupling.type_iv(k, P, grad, ((0.0, 0.0), (0.0, 0.0)))
        row_fd = (jacobian_fd(h, q) @ model.S(q, P))[0]
        np.testing.assert_allclose(phi_m[0], row_fd, atol=1e-8)
        np.testing.assert_allclose(phi_m[1], [P.r / 2, P.r / 2])          # J_h2, eq. (28)
        assert h_dot == pytest.approx(float(row_fd @ nu), abs=1e-6)
        assert b[0] == pytest.approx(float(second_derivative_along_motion(h, q, nu)[0]),
                                     rel=1e-4, abs=1e-4)
        assert decoupling.det2(phi_m) == pytest.approx(
            decoupling.det_type_iv_line(q[2], P, L, A, B), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize('L', [0.0, 0.5])
def test_type_iv_circle_against_finite_differences_and_paper(L: float) -> None:
    xf, yf, R = 20.0, 20.0, 10.0
    h = circle_h(xf, yf, R, L)
    for _ in range(8):
        q, nu = random_state()
        q[0] += 26.0
        q[1] += 14.0
        k = kin(q, nu, L)
        dx, dy = k.x_l - xf, k.y_l - yf
        dc = math.hypot(dx, dy)
        n = (dx / dc, dy / dc)
        hess = ((1 / dc - n[0] * n[0] / dc, -n[0] * n[1] / dc),
                (-n[0] * n[1] / dc, 1 / dc - n[1] * n[1] / dc))
        phi_m, b, _ = decoupling.type_iv(k, P, n, hess)
        jac = jacobian_fd(h, q)
        # PAPER_NOTES 6: third entry L[(y_l - y_f) cos phi - (x_l - x_f) sin phi] / d_c
        third = L * (dy * math.cos(q[2]) - dx * math.sin(q[2])) / dc
        assert jac[0, 2] == pytest.approx(third, abs=1e-7)
        np.testing.assert_allclose(phi_m[0], (jac @ model.S(q, P))[0], atol=1e-8)
        assert b[0] == pytest.approx(float(second_derivative_along_motion(h, q, nu)[0]),
                                     rel=1e-4, abs=1e-4)
        assert decoupling.det2(phi_m) == pytest.approx(
            decoupling.det_type_iv_circle(q[0], q[1], q[2], P, L, xf, yf), rel=1e-9, abs=1e-12)


def test_type_iv_singular_when_heading_normal_to_line() -> None:
    # line y = x: heading along the normal (135 deg) makes det Phi vanish
    det = decoupling.det_type_iv_line(math.radians(135), P, 0.0, -1.0, 1.0)
    assert det == pytest.approx(0, abs=1e-15)
    assert abs(decoupling.det_type_iv_line(math.radians(45), P, 0.0, -1.0, 1.0)) > 1e-3
    with pytest.raises(decoupling.SingularError):
        decoupling.solve2(((1.0, 2.0), (2.0, 4.0)), (1.0, 1.0))


def test_computed_torque_gives_commanded_wheel_accelerations() -> None:
    plant = Plant(P)
    inner = decoupling.ComputedTorque(P)
    for _ in range(10):
        q, nu = random_state()
        u = RNG.uniform(-5, 5, size=2)
        v, w = model.forward_speed(*nu, P), model.yaw_rate(*nu, P)
        tau = inner.torque((u[0], u[1]), v, w)
        x = (*q, *nu)
        dx = plant.derivative(x, *tau)
        np.testing.assert_allclose(dx[5:], u, atol=1e-9)


def test_computed_torque_with_model_error_differs() -> None:
    plant = Plant(P.with_mass_factors(2.0, 2.0))
    inner = decoupling.ComputedTorque(P)
    tau = inner.torque((2.0, 1.0), 1.0, 0.5)
    dx = plant.derivative((0, 0, 0, 0, 0, *model.wheel_rates(1.0, 0.5, P)), *tau)
    assert abs(dx[5] - 2.0) > 0.1


def closed_loop(outputs, x0, duration: float = 6.0, dt: float = 1e-3):
    """Integrate plant + computed torque + a decoupling law ``outputs(k) -> (Phi, b, w)``."""
    plant, inner = Plant(P), decoupling.ComputedTorque(P)
    x, hist = x0, []
    for _ in range(round(duration / dt)):
        x_o, y_o, phi = model.base_pose(x, P)
        v, w = model.forward_speed(x[5], x[6], P), model.yaw_rate(x[5], x[6], P)
        k = decoupling.kinematics(x_o, y_o, phi, v, w, P, 0.0)
        phi_m, b, target, record = outputs(k)
        u = decoupling.solve2(phi_m, (target[0] - b[0], target[1] - b[1]))
        hist.append(record)
        x = plant.step(x, inner.torque(u, v, w), dt)
    return np.array(hist)


def second_order(t, y0, yd0, k_p=1.0, k_d=2.5):
    disc = math.sqrt(k_d**2 - 4 * k_p)
    s1, s2 = (-k_d + disc) / 2, (-k_d - disc) / 2
    c2 = (yd0 - s1 * y0) / (s2 - s1)
    return (y0 - c2) * np.exp(s1 * t) + c2 * np.exp(s2 * t)


def test_implicit_path_function_eq_31_follows_the_linear_response() -> None:
    """``h_1 = f(x_l, y_l)`` for the ellipse ``x^2/16 + y^2/4 - 1 = 0`` (not a distance)."""
    def f(x, y):
        return x * x / 16 + y * y / 4 - 1

    def grad(x, y):
        return (x / 8, y / 2)

    def hess(x, y):
        return ((1 / 8, 0.0), (0.0, 1 / 2))

    def outputs(k):
        phi_m, b, h, h_dot = decoupling.type_iv_implicit(k, P, f, grad, hess)
        w1 = -2.5 * h_dot - 1.0 * h
        w2 = 1.0 * (1.0 - k.v)
        return phi_m, b, (w1, w2), (h, h_dot, k.v)

    x0 = model.state_from_pose(4.5, -P.d, math.pi / 2, P)   # P_l = P_c at (4.5, 0)
    hist = closed_loop(outputs, x0)
    t = np.arange(len(hist)) * 1e-3
    expected = second_order(t, hist[0, 0], hist[0, 1])
    assert hist[0, 0] == pytest.approx(4.5**2 / 16 - 1)
    assert np.max(np.abs(hist[:, 0] - expected)) < 2e-3
    np.testing.assert_allclose(hist[:, 2], 1 - np.exp(-t), atol=2e-3)


@pytest.mark.parametrize('kind', ['II', 'III'])
def test_type_ii_and_iii_regulate_position_and_heading(kind: str) -> None:
    target_pos, target_phi = 1.0, 0.6

    def outputs(k):
        if kind == 'II':
            phi_m, b = decoupling.type_ii(k, P)
            pos, vel = k.x_l, k.vx_l
        else:
            phi_m, b = decoupling.type_iii(k, P)
            pos, vel = k.y_l, k.vy_l
        w1 = -2.5 * vel - 1.0 * (pos - target_pos)
        w2 = -2.5 * k.w - 1.0 * (k.phi - target_phi)
        return phi_m, b, (w1, w2), (pos, k.phi)

    x0 = model.state_from_pose(0.0, 0.0, 0.3, P)
    hist = closed_loop(outputs, x0)
    t = np.arange(len(hist)) * 1e-3
    np.testing.assert_allclose(hist[:, 0] - target_pos,
                               second_order(t, hist[0, 0] - target_pos, 0.0), atol=2e-3)
    np.testing.assert_allclose(hist[:, 1] - target_phi,
                               second_order(t, 0.3 - target_phi, 0.0), atol=2e-3)
