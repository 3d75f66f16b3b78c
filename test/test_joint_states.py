"""The controller node's pure halves for joint states and the protections' diagnostics, and the
twist covariance read from odometry."""

from __future__ import annotations

import math

import pytest

from dpf_control.bags import cdr
from dpf_control.core.law.controller import Protection
from dpf_control.core.nodes.diagnostics import ERROR, OK, WARN, Status
from dpf_control.core.nodes.joint_states import JointStates
from dpf_control.core.nodes.protection_report import ProtectionWatch

NAMES = ('right_wheel_joint', 'left_wheel_joint')


def test_wheels_of_the_stamp_by_joint_name() -> None:
    js = JointStates(NAMES)
    assert js.take(3, 50, ('caster', 'left_wheel_joint', 'right_wheel_joint'),
                   (0.0, 2.0, 3.0), (0.0, -1.0, 1.5)) == ''
    w = js.wheels(3, 50, 0.25, var_v=0.01, var_w=0.04, b=0.5)
    assert (w.rate_r, w.rate_l, w.effort_r, w.effort_l, w.v_lat) == (3.0, 2.0, 1.5, -1.0, 0.25)
    assert w.noise == pytest.approx(math.sqrt(0.01 + 0.25 * 0.04))
    assert js.wheels(3, 60, 0.0) is None            # another state: odometry alone


@pytest.mark.parametrize(('names', 'velocity', 'effort', 'why'), [
    (('a', 'b'), (1.0, 2.0), (0.0, 0.0), 'without the wheel joints'),
    (NAMES, (1.0,), (0.0, 0.0), 'without a velocity and an effort'),
    (NAMES, (1.0, math.nan), (0.0, 0.0), 'NaN/inf'),
])
def test_joint_states_that_cannot_be_used_are_refused(names, velocity, effort, why) -> None:
    js = JointStates(NAMES)
    assert why in js.take(1, 0, names, velocity, effort)
    assert js.refused == 1 and js.wheels(1, 0, 0.0) is None


def test_twist_variances_read_from_odometry() -> None:
    enc = cdr.OdometryEncoder('odom', 'base_link')
    twist = [0.0] * 36
    twist[0], twist[35] = 0.0004, 0.0009
    enc.set_covariance([0.0] * 36, twist)
    data = enc.encode(1, 2, (0.0,) * 6 + (1.0,), (0.0,) * 6)
    assert cdr.decode_twist_variances(data) == (0.0004, 0.0009)
    with pytest.raises(cdr.CdrError):
        cdr.decode_twist_variances(data[:100])


def _ok() -> Status:
    return Status(OK, 'follow', {'steps': '10'})


def test_protections_warn_how_long_and_runaway_is_an_error() -> None:
    watch = ProtectionWatch()
    for k in range(11):      # 0.1 s slipping and held, estimates at a bound for 0.1 s
        watch.step(Protection(True, True, 0.01 * k, 0.01 * k, 0.3, 0.4, True, 0.01 * k,
                              ('m_c',)), 0.01 * k)
    status = watch.report(_ok())
    assert status.level == WARN
    assert 'slipping: 0.10 s' in status.message and 'mu learned 0.40' in status.message
    assert 'observer held for 0.10 s' in status.message
    assert 'estimates at bounds for 0.10 s: m_c' in status.message
    assert status.values['steps'] == '10' and status.values['slip_time'] == '0.1'
    watch.clear()
    watch.step(Protection(True, runaways=1, braking=True), 1.0)
    status = watch.report(Status(WARN, 'near singular', {}))
    assert status.level == ERROR and status.message.startswith('near singular; runaway')
    watch.clear()
    watch.step(Protection(True), 2.0)
    assert watch.report(_ok()) == Status(OK, 'follow', {**_ok().values, 'slip_time': '0',
                                                         'held_for': '0', 'at_bounds_for': '0',
                                                         'runaways': '0', 'traction_mu': 'nan'})


def test_steps_without_joint_states_add_nothing() -> None:
    watch = ProtectionWatch()
    watch.step(Protection(), 1.0)
    assert watch.report(_ok()) == _ok()
