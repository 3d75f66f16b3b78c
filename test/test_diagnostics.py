"""The controller's diagnostics: the level rules (pure) and ``/diagnostics`` from the node."""

from __future__ import annotations

import math

import pytest

from dpf_control.bags import controller_state as cs
from dpf_control.core.law.regime import Regime
from dpf_control.core.nodes.diagnostics import (
    DEFAULTS,
    ERROR,
    OK,
    WARN,
    ProgressWatch,
    Thresholds,
    Window,
    assess,
    check_period,
)

TH = Thresholds()


def window(steps: int = 100, *, saturated: int = 0, regime: Regime = Regime.FOLLOW,
           det: float = 4.5e-3) -> Window:
    w = Window()
    for i in range(steps):
        w.add(regime=regime, det_phi=det, saturated=i < saturated, det_warn=TH.det_warn)
    return w


def healthy(**changes: object) -> dict[str, object]:
    args: dict[str, object] = dict(has_path=True, finished=False, odom_age=0.01,
                                   stalled_for=0.0, torque_publishers=1, regime=Regime.FOLLOW)
    args.update(changes)
    return args


def test_following_is_ok() -> None:
    status = assess(window(), TH, **healthy())   # type: ignore[arg-type]
    assert status.level == OK and status.message == 'follow'
    assert status.values['steps'] == '100' and status.values['saturated_fraction'] == '0'
    assert float(status.values['min_abs_det_phi']) == pytest.approx(4.5e-3)


def test_finished_is_ok() -> None:
    status = assess(window(), TH, **healthy(finished=True))   # type: ignore[arg-type]
    assert status.level == OK and status.message.startswith('finished')


@pytest.mark.parametrize('case, expected', [
    ({'has_path': False}, 'no path yet'),
    ({'odom_age': 2.5}, 'no new odometry for 2.5 s'),
    ({'odom_age': math.inf}, 'no odometry yet'),
])
def test_warnings_of_the_inputs(case: dict[str, object], expected: str) -> None:
    status = assess(window(), TH, **healthy(**case))   # type: ignore[arg-type]
    assert status.level == WARN and status.message == expected


def test_odometry_just_under_the_timeout_is_ok() -> None:
    assert assess(window(), TH, **healthy(odom_age=1.9)).level == OK   # type: ignore[arg-type]


def test_saturation_warns_above_the_fraction_only() -> None:
    assert assess(window(100, saturated=25), TH, **healthy()).level == OK  # type: ignore[arg-type]
    status = assess(window(100, saturated=26), TH, **healthy())   # type: ignore[arg-type]
    assert status.level == WARN and status.message == 'torque saturated in 26 % of the steps'
    assert status.values['saturated_fraction'] == '0.26'


@pytest.mark.parametrize('regime, det', [(Regime.ALIGN, 0.015), (Regime.SINGULAR, 0.0),
                                         (Regime.FOLLOW, 9e-4)])
def test_near_singular_warns(regime: Regime, det: float) -> None:
    w = window(90)
    w.add(regime=regime, det_phi=det, saturated=False, det_warn=TH.det_warn)
    status = assess(w, TH, **healthy())   # type: ignore[arg-type]
    assert status.level == WARN and status.message.startswith('near singular in 1 of 91 steps')


def test_velocity_laws_without_a_determinant_are_not_singular() -> None:
    status = assess(window(det=math.nan, regime=Regime.PURSUIT), TH,
                    **healthy(regime=Regime.PURSUIT))   # type: ignore[arg-type]
    assert status.level == OK and status.values['min_abs_det_phi'] == 'inf'


@pytest.mark.parametrize('case, expected', [
    ({'stalled_for': 5.0}, 'stuck: no progress for 5.0 s'),
    ({'torque_publishers': 2}, '2 publishers on wheel_torques'),
])
def test_errors(case: dict[str, object], expected: str) -> None:
    status = assess(window(), TH, **healthy(**case))   # type: ignore[arg-type]
    assert status.level == ERROR and status.message.startswith(expected)


def test_refused_odometry_is_an_error_and_warnings_are_listed_too() -> None:
    w = window(10, saturated=10)
    w.refused_odometry = 3
    status = assess(w, TH, **healthy())   # type: ignore[arg-type]
    assert status.level == ERROR
    assert status.message == ('3 odometry messages with NaN/inf refused (zero torque sent); '
                              'torque saturated in 100 % of the steps')


def test_an_empty_window_waits() -> None:
    status = assess(Window(), TH, **healthy())   # type: ignore[arg-type]
    assert status.level == OK and status.message == 'waiting'


def test_window_clear_and_minimum() -> None:
    w = window(3, det=-2e-3)
    w.add(regime=Regime.FOLLOW, det_phi=-1.5e-3, saturated=True, det_warn=TH.det_warn)
    assert (w.steps, w.saturated, w.min_abs_det) == (4, 1, 1.5e-3)
    w.add(regime=Regime.PURSUIT, det_phi=math.nan, saturated=False, det_warn=TH.det_warn)
    assert (w.steps, w.min_abs_det, w.near_singular) == (5, 1.5e-3, 0)
    w.clear()
    assert (w.steps, w.saturated, w.min_abs_det) == (0, 0, math.inf)


def test_progress_watch() -> None:
    watch = ProgressWatch(distance=0.02, speed=0.05)
    assert watch.stalled_for == 0.0
    for k in range(11):                     # 1 mm per 0.1 s: below 2 cm in 1 s
        watch.update(0.1 * k, 0.001 * k, 0.0, 1.0, False)
    assert watch.stalled_for == pytest.approx(1.0)
    watch.update(1.1, 0.03, 0.0, 1.0, False)   # 3 cm from the anchor: progress
    assert watch.stalled_for == 0.0
    watch.update(3.0, 0.03, 0.0, 1.0, False)
    assert watch.stalled_for == pytest.approx(1.9)
    watch.update(4.0, 0.03, 0.0, 0.0, False)   # no speed commanded: not stuck
    assert watch.stalled_for == 0.0
    watch.update(9.0, 0.03, 0.0, 1.0, True)    # finished: not stuck
    assert watch.stalled_for == 0.0
    watch.update(10.0, 0.03, 0.0, 1.0, False)
    watch.update(2.0, 0.03, 0.0, 1.0, False)   # time went back (a restarted simulator)
    assert watch.stalled_for == 0.0
    watch.reset()
    assert watch.stalled_for == 0.0


@pytest.mark.parametrize('name, value', [('det_warn', 0.0), ('stuck_time', math.inf),
                                         ('saturation_warn', 1.5), ('odom_timeout', True)])
def test_bad_thresholds_are_refused(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=f'diagnostics.{name}'):
        Thresholds(**{name: value})   # type: ignore[arg-type]


def test_period_and_parameters() -> None:
    assert check_period(0) == 0.0 and check_period(1.0) == 1.0
    with pytest.raises(ValueError, match='diagnostics_period'):
        check_period(-1.0)
    assert DEFAULTS['diagnostics_period'] == 1.0
    assert {k for k in DEFAULTS if k.startswith('diagnostics.')} == {
        'diagnostics.' + k for k in ('det_warn', 'saturation_warn', 'odom_timeout',
                                     'stuck_time', 'stuck_distance', 'stuck_speed')}


def test_state_fields_round_trip() -> None:
    names, values = cs.encode(1.5, mode='path_following', regime='align', segment=2, h1=0.1,
                              h1_dot=-0.2, speed_error=0.3, det_phi=4e-3, saturated=True,
                              finished=False, law='dob', tau_r=1.0, tau_l=-1.0,
                              desired_speed=0.8, estimates={'dob.h1': 0.01})
    assert names[:len(cs.STATE_FIELDS)] == cs.STATE_FIELDS and names[-1] == 'dob.h1'
    got = cs.decode(cs.label(names), values)
    assert got['t'] == 1.5 and got['segment'] == 2.0 and got['saturated'] == 1.0
    assert cs.name_of(got['mode'], cs.MODES) == 'path_following'
    assert cs.name_of(got['regime'], cs.REGIMES) == 'align'
    assert cs.name_of(got['law'], cs.LAWS) == 'dob'
    assert cs.code('other', cs.REGIMES) == -1.0 and cs.name_of(-1.0, cs.REGIMES) == ''
    names, values = cs.encode(1.5, mode='stanley', regime='stanley', segment=0, h1=0.1,
                              h1_dot=math.nan, speed_error=0.3, det_phi=math.nan,
                              saturated=False, finished=False, law='paper', tau_r=1.0,
                              tau_l=-1.0, desired_speed=0.8)
    assert 'det_phi' not in names and 'h1_dot' not in names and 'h1' in names   # no NaN sent
    assert all(math.isfinite(v) for v in values) and len(names) == len(values)
    with pytest.raises(ValueError, match='2 fields for 3 numbers'):
        cs.decode('a,b', [1.0, 2.0, 3.0])


def test_simulator_status_per_level() -> None:
    from dpf_control.core.nodes.sim_diagnostics import Counters, simulator_status

    zero = Counters(0, 0, 0)
    ok = simulator_status(Counters(1, 2, 3), Counters(1, 2, 3), mode='lockstep',
                          sim_time=1.5, steps=150, stopped=False)
    assert (ok.level, ok.message) == (OK, 'lockstep, t = 1.500 s')
    assert ok.values['ignored_commands'] == '2' and ok.values['window_ignored'] == '0'
    done = simulator_status(zero, zero, mode='lockstep', sim_time=6.0, steps=600, stopped=True)
    assert done.level == OK and done.message.startswith('stopped at stop_time')
    warn = simulator_status(Counters(2, 1, 0), zero, mode='realtime', sim_time=1.0, steps=100,
                            stopped=False)
    assert warn.level == WARN
    assert warn.message == ('2 malformed torque commands rejected; 1 commands ignored (a state '
                            'answered already or not sent yet)')
    error = simulator_status(Counters(0, 5, 4), Counters(0, 1, 0), mode='lockstep',
                             sim_time=1.0, steps=100, stopped=False)
    assert error.level == ERROR and error.message.startswith('4 commands from a second')
    assert error.values['window_ignored'] == '4' and error.values['conflicting_commands'] == '4'


# --- the node ------------------------------------------------------------------------------


@pytest.mark.ros
def test_node_reports_warn_without_a_path_and_ok_while_following(ros_context,
                                                                  executor) -> None:
    import rclpy.node
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Float64
    from test_controller_node import MIXED, path_msg, start_pair

    from dpf_control.core.paths.path import to_poses
    from dpf_control.ros.controller_node import LATCHED
    from dpf_control.ros.rosutil import spin_until

    _, ctl = start_pair(ros_context, executor, (-1.0, 0.0, 0.0), diagnostics_period=0.2)
    node = rclpy.node.Node('listener', context=ros_context)
    executor.add_node(node)
    reports: list = []
    node.create_subscription(DiagnosticArray, '/diagnostics',
                             lambda m: reports.extend(m.status), 10)
    assert spin_until(executor, lambda: any(r.name.endswith(': control') for r in reports), 10.0)
    first = next(r for r in reports if r.name.endswith(': control'))
    assert first.name == '/dpf_controller: control' and first.hardware_id == '/dpf_controller'
    assert first.level == bytes([WARN]) and first.message == 'no path yet'  # odometry comes

    node.create_publisher(Float64, '/desired_speed', 10).publish(Float64(data=0.5))
    node.create_publisher(type(path_msg(to_poses(MIXED))), '/path', LATCHED).publish(
        path_msg(to_poses(MIXED)))
    assert spin_until(executor, lambda: ctl.steps > 0, 10.0)
    del reports[:]

    def following_ok() -> bool:
        return any(r.level == bytes([OK]) and r.message == 'follow' for r in reports
                   if r.name.endswith(': control'))

    assert spin_until(executor, following_ok, 30.0), [(r.level, r.message) for r in reports]
    ok = next(r for r in reports if r.level == bytes([OK]) and r.name.endswith(': control'))
    values = {kv.key: kv.value for kv in ok.values}
    assert int(values['steps']) > 0 and values['has_path'] == 'true'
    assert values['torque_publishers'] == '1'
    assert not ctl.last_output.finished
    # the simulator reports too (default period 1 s): one controller, nothing ignored
    assert spin_until(executor, lambda: any(r.name == '/dpf_simulator: simulation'
                                            for r in reports), 10.0)
    sim = next(r for r in reports if r.name == '/dpf_simulator: simulation')
    assert sim.level == bytes([OK]) and sim.message.startswith('lockstep, t = ')
