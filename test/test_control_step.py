"""The control step's arithmetic on floats and on arrays: the same numbers, robot by robot.

``Controller`` calls :mod:`dpf_control.core.law.control_step` and
:mod:`dpf_control.core.law.decoupling` with floats and ``FLOAT_OPS``, ``BatchController`` with
arrays and ``ARRAY_OPS``; where only arithmetic and the exact operations are involved, the two give
the same bits.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from dpf_control.core.law import control_step, decoupling
from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.ops import ARRAY_OPS, FLOAT_OPS
from dpf_sim import model

N = 400
RNG = np.random.default_rng(11)
CFG = ControllerConfig(torque_limit=20.0)
K = control_step.loop_constants(lambda fn: fn(CFG))


def column(low: float, high: float) -> np.ndarray:
    return RNG.uniform(low, high, N)


def mask(p: float = 0.5) -> np.ndarray:
    return RNG.uniform(0.0, 1.0, N) < p


def per_robot(fn, *args):
    """``fn`` evaluated on each robot's floats (numpy bools as Python bools)."""
    def item(a, i):
        if isinstance(a, np.ndarray):
            value = a[i].item()
            return value
        if isinstance(a, tuple):
            return tuple(item(x, i) for x in a)
        return a
    return [fn(*(item(a, i) for a in args)) for i in range(N)]


def assert_same(batch, singles) -> None:
    batch = batch if isinstance(batch, tuple) else (batch,)
    for j, part in enumerate(batch):
        want = np.array([s[j] if isinstance(s, tuple) else s for s in singles])
        got = np.broadcast_to(part, want.shape)
        np.testing.assert_array_equal(got, want, err_msg=f'result {j}')


def test_exact_operations_agree_and_the_others_to_an_ulp() -> None:
    x, y = column(-5.0, 5.0), column(-5.0, 5.0)
    x[:5] = (math.nan, math.inf, -math.inf, 0.0, -0.0)
    cond = mask()
    for name, args in (('clip', (x, -1.0, 2.0)), ('where', (cond, x, y)),
                       ('minimum', (x, y)), ('maximum', (x, y)), ('not_', (cond,)),
                       ('isfinite', (x,))):
        f, a = getattr(FLOAT_OPS, name), getattr(ARRAY_OPS, name)
        got = a(*args)
        want = per_robot(f, *args)
        finite = np.isfinite(x)
        if name in ('minimum', 'maximum', 'clip'):   # NaN order is not specified
            np.testing.assert_array_equal(got[finite], np.array(want)[finite], err_msg=name)
        else:
            np.testing.assert_array_equal(got, want, err_msg=name)
    for name, args in (('tanh', (x[5:],)), ('arctan2', (x[5:], y[5:])),
                       ('hypot', (x[5:], y[5:]))):
        got = getattr(ARRAY_OPS, name)(*args)
        want = np.array([getattr(FLOAT_OPS, name)(*a) for a in zip(*args, strict=True)])
        assert np.all(np.abs(got - want) <= 2 * np.spacing(np.abs(want))), name


def test_linearisation_is_the_same_on_floats_and_arrays() -> None:
    x_o, y_o, phi = column(-9, 9), column(-9, 9), column(-4, 4)
    v, w = column(-3, 3), column(-2, 2)
    cs, sn = np.cos(phi), np.sin(phi)
    args = (x_o, y_o, cs, sn, v, w, K.e, K.half_r, K.ec)
    ref = decoupling.reference_point(*args)
    assert_same(ref[:4], per_robot(lambda *a: decoupling.reference_point(*a)[:4], *args))
    assert_same(ref[4], per_robot(lambda *a: decoupling.reference_point(*a)[4], *args))
    assert_same(ref[5], per_robot(lambda *a: decoupling.reference_point(*a)[5], *args))
    _, _, vx, vy, ju, a0 = ref
    t = column(-math.pi, math.pi)
    tx, ty = np.cos(t), np.sin(t)
    kappa, h = column(-0.5, 0.5), column(-1.0, 1.0)
    rows = (-ty, tx, tx, ty, kappa, h, ju, a0, vx, vy)
    assert_same(decoupling.signed_distance_rows(*rows),
                per_robot(decoupling.signed_distance_rows, *rows))
    solve = (ju[0], ju[1], ju[2], ju[3], column(-5, 5), column(-5, 5))
    assert_same(decoupling.solve2_terms(*solve, det_tol=None),
                per_robot(lambda *a: decoupling.solve2_terms(*a, det_tol=None), *solve))
    torque = (K.h11, K.h12, K.mcd, K.half_r, K.c, column(-9, 9), column(-9, 9), v, w)
    assert_same(decoupling.computed_torque(*torque),
                per_robot(decoupling.computed_torque, *torque))
    bias = (column(0, 20), K.half_r, K.c, v, w)
    assert_same(model.bias_torques(*bias), per_robot(model.bias_torques, *bias))


def test_outer_loops_are_the_same_on_floats_and_arrays() -> None:
    h, h_dot, v_ref, v = column(-3, 3), column(-2, 2), column(-2, 3), column(-1, 4)
    align, kappa = column(-1, 1), column(-1.2, 1.2)
    follows = mask()
    cases = [
        (control_step.follow_regime, (follows, align, kappa, h)),
        (control_step.distance_command, (h, h_dot, v_ref)),
        (control_step.desired_speed, (column(-9, 9),)),
        (control_step.speed_command, (v_ref, v, column(-1, 5), mask(), column(-1, 1), mask(),
                                      column(-3, 3))),
        (control_step.plan_feedforward, (column(0.2, 3), column(-2, 2), mask(), column(-1, 1),
                                         column(-1, 1), column(-2, 2), column(-2, 2), kappa,
                                         h, v)),
    ]
    for fn, args in cases:
        batch = fn(K, *args, ARRAY_OPS) if fn is not control_step.speed_command else \
            fn(K, *args[:4], ARRAY_OPS, *args[4:])
        if fn is control_step.speed_command:
            singles = per_robot(lambda *a, fn=fn: fn(K, *a[:4], FLOAT_OPS, *a[4:]), *args)
        else:
            singles = per_robot(lambda *a, fn=fn: fn(K, *a, FLOAT_OPS), *args)
        if fn is control_step.plan_feedforward:   # the ceiling counts only where capped
            ff, capped, ceiling = batch
            batch = (ff, capped, np.where(capped, ceiling, 0.0))
            singles = [(f, c, e if c else 0.0) for f, c, e in singles]
        assert_same(batch, singles)
    u0, u1, dt = column(-40, 40), column(-40, 40), column(-0.01, 0.02)
    assert_same(control_step.bound_speed(K, u0, u1, v, dt, ARRAY_OPS),
                per_robot(lambda *a: control_step.bound_speed(K, *a, FLOAT_OPS), u0, u1, v, dt))


def test_path_following_accelerations_are_the_same_on_floats_and_arrays() -> None:
    """``follow_accelerations`` with its bundles: a robot in ``follow`` gets the same bits from
    the batch as alone; in ``align`` (numpy's arctan2 and tanh against libm's) to an ulp or
    two."""
    phi, v, w = column(-4, 4), column(-1, 3), column(-2, 2)
    cs, sn = np.cos(phi), np.sin(phi)
    point = decoupling.reference_point(column(-9, 9), column(-9, 9), cs, sn, v, w, K.e,
                                       K.half_r, K.ec)
    t = column(-math.pi, math.pi)
    frame = control_step.PathFrame(column(-0.5, 0.5), column(-0.5, 0.5), np.cos(t), np.sin(t),
                                   -np.sin(t), np.cos(t))
    motion = control_step.Motion(phi, v, w, frame.tx * cs + frame.ty * sn)
    follow = mask(0.6)
    for plan in (None, (column(0.3, 3), column(-2, 2))):
        speed = control_step.SpeedTarget(column(0, 3), plan, mask(0.3), column(-1, 4))
        batch = control_step.follow_accelerations(
            K, ARRAY_OPS, regimes=control_step.Regimes(follow, True, True), point=point,
            motion=motion, frame=frame, speed=speed)

        def one(f, point, motion, frame, speed):
            return control_step.follow_accelerations(
                K, FLOAT_OPS, regimes=control_step.Regimes(f, f, not f), point=point,
                motion=control_step.Motion(*motion), frame=control_step.PathFrame(*frame),
                speed=control_step.SpeedTarget(*speed))

        singles = per_robot(one, follow, point, tuple(motion), tuple(frame), tuple(speed))
        assert_same(tuple(np.where(follow, part, 0.0) for part in batch),
                    [tuple(x if f else 0.0 for x in s) for f, s in zip(follow, singles,
                                                                       strict=True)])
        for j, part in enumerate(batch[:3]):    # (to rounding, relative to the magnitude)
            want = np.array([s[j] for s in singles])
            scale = np.max(np.abs(want[~follow]))
            np.testing.assert_allclose(part[~follow], want[~follow], rtol=0, atol=1e-13 * scale)


def test_torques_are_the_same_on_floats_and_arrays_and_scaled_together() -> None:
    u0, u1, v, w = column(-90, 90), column(-90, 90), column(-3, 3), column(-2, 2)
    u0[:3] = (math.nan, math.inf, 1.0)
    usable = mask(0.9)
    with np.errstate(all='ignore'):      # as the batch core runs (NaN and inf on purpose)
        batch = control_step.torques(K, ARRAY_OPS, u0, u1, v, w, False, None, None, usable)
        raw_r, raw_l = decoupling.computed_torque(K.h11, K.h12, K.mcd, K.half_r, K.c, u0, u1, v, w)
    singles = per_robot(lambda *a: control_step.torques(K, FLOAT_OPS, *a[:4], False, None,
                                                        None, a[4]), u0, u1, v, w, usable)
    assert_same(batch, singles)
    tau_r, tau_l, saturated, ok = batch
    peak = np.maximum(np.abs(raw_r), np.abs(raw_l))
    assert not ok[0] and not ok[1] and np.all(ok[3:] == usable[3:])
    assert np.all(tau_r[~ok] == 0.0) and np.all(tau_l[~ok] == 0.0) and np.all(saturated[~ok])
    over = ok & (peak > CFG.torque_limit)
    assert over.any() and (ok & ~over).any()
    np.testing.assert_allclose(np.maximum(np.abs(tau_r), np.abs(tau_l))[over],
                               CFG.torque_limit, rtol=1e-15)
    np.testing.assert_allclose(tau_r[over] * raw_l[over], tau_l[over] * raw_r[over], rtol=1e-12)
    assert np.all(tau_r[ok & ~over] == raw_r[ok & ~over]) and not saturated[ok & ~over].any()


def test_one_robot_constants_are_the_batch_columns() -> None:
    """``loop_constants`` gives a float per value for one robot and a column for a batch."""
    configs = [CFG, ControllerConfig(L=0.4, torque_limit=50.0)]
    batch = control_step.loop_constants(
        lambda fn: np.array([float(fn(c)) for c in configs]))
    for j, cfg in enumerate(configs):
        single = control_step.loop_constants(lambda fn, cfg=cfg: fn(cfg))
        for name, value in vars(single).items():
            got = getattr(batch, name)     # a flag no robot has is False (the step skips it)
            assert float(got if got is False else got[j]) == value, name
    assert SimpleNamespace is type(batch)
    with pytest.raises(decoupling.SingularError):
        decoupling.solve2_terms(1.0, 2.0, 2.0, 4.0, 1.0, 1.0)
