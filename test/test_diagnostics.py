"""The controller's diagnostics: the level rules (pure) and ``/diagnostics`` from the node."""

from __future__ import annotations

import itertools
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


def crawl(watch: ProgressWatch, t0: float, t1: float, speed: float, reference: float = 1.0,
          x0: float = 0.0, desired: float = 1.0, period: float = 0.01) -> list[bool]:
    """Feed ``watch`` a robot moving at ``speed`` from ``x0`` over ``[t0, t1)`` at 100 Hz; the
    stuck flag after each sample."""
    out = []
    for k in range(round((t1 - t0) / period)):
        t = t0 + k * period
        watch.update(t, x0 + speed * (t - t0), 0.0, desired, False, reference)
        out.append(watch.stuck)
    return out


def changes(flags: list[bool]) -> int:
    return sum(a != b for a, b in itertools.pairwise(flags))


def test_a_crawl_far_below_the_commanded_speed_is_stuck_and_stays_so() -> None:
    """6 mm/s where 1 m/s is commanded: 3 cm in 5 s passes the 2 cm floor but is 0.6 % of the
    5 m commanded (the crawl of a robot whose motors cannot beat its friction)."""
    watch = ProgressWatch(distance=0.02, speed=0.05, time=5.0, fraction=0.1)
    flags = crawl(watch, 0.0, 20.0, 0.006)
    assert not any(flags[:499]) and all(flags[500:]) and changes(flags) == 1
    assert watch.stalled_for == pytest.approx(5.0 + 15.0 - 0.01, abs=0.02)
    travel, commanded = watch.window()
    assert commanded == pytest.approx(5.0, abs=0.02) and 0.02 <= travel <= 0.04


def test_travel_as_commanded_is_not_stuck_and_the_reference_is_what_counts() -> None:
    watch = ProgressWatch(distance=0.02, speed=0.05, time=5.0, fraction=0.1)
    assert not any(crawl(watch, 0.0, 20.0, 0.9))            # 0.9 m/s of 1 m/s
    # the speed plan holds the reference at 0.2 m/s on a tight arc while v_d is 3 m/s: the
    # robot at 0.18 m/s makes the progress it is commanded to (6 % of v_d's)
    watch = ProgressWatch(distance=0.02, speed=0.05, time=5.0, fraction=0.1)
    assert not any(crawl(watch, 0.0, 20.0, 0.18, reference=0.2, desired=3.0))
    # the reference unknown (NaN): v_d is what is commanded
    watch = ProgressWatch(distance=0.02, speed=0.05, time=5.0, fraction=0.1)
    assert all(crawl(watch, 0.0, 20.0, 0.18, reference=math.nan, desired=3.0)[500:])


def test_stuck_clears_only_at_twice_the_travel_that_set_it() -> None:
    watch = ProgressWatch(distance=0.02, speed=0.05, time=5.0, fraction=0.1)
    assert crawl(watch, 0.0, 10.0, 0.01)[-1]                   # 1 % of commanded: stuck
    held = crawl(watch, 10.0, 30.0, 0.15, x0=0.1)             # 15 %: between 10 % and 20 %
    assert all(held) and watch.stalled_for > 20.0
    freed = crawl(watch, 30.0, 40.0, 0.3, x0=3.1)             # 30 %: clears within a window
    assert changes(freed) == 1 and not freed[-1] and watch.stalled_for == 0.0
    # the same 15 % from a fresh start is never stuck
    watch = ProgressWatch(distance=0.02, speed=0.05, time=5.0, fraction=0.1)
    assert not any(crawl(watch, 0.0, 20.0, 0.15))


def test_odometry_noise_below_the_hop_distance_adds_no_travel() -> None:
    watch = ProgressWatch(distance=0.02, speed=0.05, time=5.0, fraction=0.1)
    for k in range(600):                                      # +-5 mm around one point
        watch.update(0.01 * k, 0.005 * (-1) ** k, 0.004 * (-1) ** (k // 3), 1.0, False, 1.0)
    assert watch.stuck and watch.window()[0] == 0.0


def test_the_window_restarts_when_nothing_is_commanded_or_time_goes_back() -> None:
    watch = ProgressWatch(distance=0.02, speed=0.05, time=5.0, fraction=0.1)
    assert crawl(watch, 0.0, 6.0, 0.0)[-1]
    watch.update(6.0, 0.0, 0.0, 0.0, False)        # no speed commanded: not stuck
    assert not watch.stuck and watch.stalled_for == 0.0
    assert not any(crawl(watch, 6.0, 10.0, 0.0))   # the window fills again first
    assert crawl(watch, 10.0, 12.0, 0.0)[-1]
    watch.update(12.0, 0.0, 0.0, 1.0, True)        # finished
    assert not watch.stuck
    assert crawl(watch, 12.0, 18.0, 0.0)[-1]
    watch.update(2.0, 0.0, 0.0, 1.0, False)        # time went back (a restarted simulator)
    assert not watch.stuck
    assert crawl(watch, 2.0, 8.0, 0.0)[-1]
    watch.reset()
    assert not watch.stuck and watch.window() == (0.0, 0.0)


def test_what_is_left_of_the_path_bounds_what_is_commanded() -> None:
    """Stopping at the last point the law slows below its reference (v_d): a robot that
    creeps the last centimetres to the end is not stuck; one held a metre before it is."""
    watch = ProgressWatch(distance=0.02, speed=0.05, time=5.0, fraction=0.1)
    x, flags = 0.0, []
    for k in range(2000):                     # approaching x = 2 m, halving the gap per second
        t = 0.01 * k
        x = 2.0 * (1.0 - 0.5 ** t)
        watch.update(t, x, 0.0, 3.0, False, 3.0, left=2.0 - x)
        flags.append(watch.stuck)
    assert not any(flags)
    watch = ProgressWatch(distance=0.02, speed=0.05, time=5.0, fraction=0.1)
    for k in range(600):
        watch.update(0.01 * k, 1.0, 0.0, 3.0, False, 3.0, left=1.0)
    assert watch.stuck and watch.window()[1] == 1.0


def _closed_loop_stuck(spec: str, speed: float, pose=(0.0, 0.0, 0.0), duration: float = 40.0,
                       torque_limit: float = 200.0, noise=None, **config) -> list[float]:
    """The times (s) a pure closed loop (controller and plant, 100 Hz) is found stuck by the
    node's :class:`Monitor`."""
    import dataclasses

    from dpf_control.core.law.controller import ControllerConfig
    from dpf_control.core.modes import make_controller
    from dpf_control.core.nodes.diagnostics import Monitor
    from dpf_control.core.paths.pathspec import parse_spec_text
    from dpf_sim.integrate import Plant
    from dpf_sim.model import base_pose, forward_speed, state_from_pose, yaw_rate
    from dpf_sim.noise import Measurement, MeasurementNoise, NoiseOptions
    from dpf_sim.params import PlantOptions

    cfg = dataclasses.replace(ControllerConfig(), torque_limit=torque_limit, **config)
    plant = Plant(cfg.model, PlantOptions(torque_limit=torque_limit))
    ctl = make_controller(cfg)
    ctl.set_path(parse_spec_text(spec), *pose)
    monitor = Monitor(TH, clock=lambda: 0.0)
    measure = MeasurementNoise(noise or NoiseOptions())
    x = state_from_pose(*pose, cfg.model)
    stuck = []
    for k in range(round(duration / 0.01)):
        t = 0.01 * k
        xo, yo, yaw = base_pose(x, cfg.model)
        v, w = forward_speed(x[5], x[6], cfg.model), yaw_rate(x[5], x[6], cfg.model)
        m = measure.apply(Measurement(xo, yo, yaw, v, w, (x[3], x[4]), (x[5], x[6])))
        out = ctl.step(t, m.x, m.y, m.yaw, m.linear, m.angular, speed)
        monitor.step(out, t, m.x, m.y, speed, ctl.path, m.linear)
        if monitor.watch.stuck:
            stuck.append(t)
        x = plant.step(x, (out.tau_r, out.tau_l), 0.01, 2)
    assert out.finished or duration < 40.0
    return stuck


MIXED_SPEC = 'start 0 0 0; line 5; arc 3 90; line 4; arc -2 90'
ARCS_SPEC = 'start 0 0 0; line 6; arc 0.5 180; line 6; arc 0.6 180; line 6'


@pytest.mark.parametrize('case', [
    dict(spec=MIXED_SPEC, speed=1.0),
    dict(spec='start 0 0 0; line 10', speed=1.0, pose=(0.0, 0.5, math.pi)),   # facing away
    dict(spec='start 0 0 0; line 10', speed=0.5, pose=(-1.0, 2.0, -1.5)),
    dict(spec=ARCS_SPEC, speed=3.0, torque_limit=15.0),    # the speed plan binds on the arcs
    dict(spec=MIXED_SPEC, speed=1.0, mode='trajectory_tracking', pose=(-1.0, 1.0, 0.0)),
], ids=['mixed', 'facing-away', 'far-off', 'planned-arcs', 'tracking'])
def test_normal_runs_are_never_stuck(case) -> None:
    assert _closed_loop_stuck(**case) == []


def test_a_noisy_run_is_never_stuck() -> None:
    from dpf_sim.noise import NoiseOptions

    noise = NoiseOptions(position=0.01, yaw=0.01, linear=0.05, angular=0.05, seed=1)
    assert _closed_loop_stuck('start 0 0 0; line 30', 0.5, duration=20.0, noise=noise) == []


def test_the_stuck_message_says_how_far_against_how_far_commanded() -> None:
    status = assess(window(), TH, **healthy(stalled_for=6.0,  # type: ignore[arg-type]
                                            progress=(0.03, 5.0)))
    assert status.level == ERROR
    assert status.message == ('stuck: 3.0 cm travelled where 5.00 m were commanded (0.6 %), '
                              'short for 6.0 s')
    assert status.values['travelled'] == '0.03' and status.values['commanded_distance'] == '5'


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
                                     'stuck_time', 'stuck_distance', 'stuck_speed',
                                     'stuck_fraction')}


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


@pytest.mark.ros
@pytest.mark.parametrize('coulomb', [1.5, 3.0], ids=['crawling', 'held-firmly'])
def test_node_reports_a_robot_held_by_its_motors_as_stuck_without_flapping(ros_context,
                                                                           executor,
                                                                           coulomb) -> None:
    """The plant's motors give 1 N m against 1.5 N m (3 N m) of Coulomb friction per wheel:
    the robot crawls at ~6 mm/s (~2.6 mm/s) where 1 m/s is commanded. ERROR *stuck* from about
    5 s of odometry time on, and it stays ERROR (the report is sampled at every spin for 25 s
    of simulated time; before, the crawl was only WARN *saturated* and the slower one flapped
    between ERROR and WARN)."""
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64
    from test_controller_node import Probe, path_msg

    from dpf_control.core.paths.geometry import Line
    from dpf_control.core.paths.path import GeometricPath, to_poses
    from dpf_control.ros.controller_node import ControllerNode
    from dpf_control.ros.rosutil import spin_until
    from dpf_control.ros.simulator_node import SimulatorNode

    sim = SimulatorNode(context=ros_context, parameter_overrides=[
        Parameter('plant.torque_limit', value=1.0),
        Parameter('plant.coulomb_friction', value=coulomb)])
    ctl = ControllerNode(context=ros_context)
    executor.add_node(sim)
    executor.add_node(ctl)
    x_start = sim.state[0]     # the centre of mass
    probe = Probe(ros_context, executor)
    probe.speed_pub.publish(Float64(data=1.0))
    probe.path_pub.publish(path_msg(to_poses(GeometricPath([Line((0.0, 0.0), (50.0, 0.0))]))))
    samples: list[tuple[float, int, str]] = []

    def sample() -> bool:
        if ctl.steps:
            report = ctl.diagnostic_status()
            samples.append((sim.sim_time, report.level, report.message))
        return sim.sim_time >= 25.0

    assert spin_until(executor, sample, 120.0), sim.sim_time
    x_travelled = sim.state[0] - x_start
    assert 0.03 < x_travelled < 0.3, x_travelled            # a crawl, 1-12 mm/s
    errors = [i for i, (_, level, _) in enumerate(samples) if level == ERROR]
    assert errors, samples[-1]
    first = errors[0]
    assert 4.5 <= samples[first][0] <= 7.0, samples[first]
    assert all(level == ERROR and message.startswith('stuck: ')
               for _, level, message in samples[first:]), samples[first:]
    assert 'were commanded' in samples[-1][2]


def test_the_sender_tally_counts_only_commands_that_arrive() -> None:
    from dpf_control.core.nodes.torque_senders import SenderTally

    tally = SenderTally('/dpf_controller#1')
    tally.seen('/dpf_controller#1')
    assert tally.count == 1 and tally.names() == []
    tally.sent_unnamed()                    # its own zero torque on deactivate
    tally.seen(None)
    assert tally.count == 1
    tally.seen('/other#2')
    tally.seen('/other#2')
    tally.seen(None)                        # a plain [tau_r, tau_l] publisher
    assert tally.count == 3 and tally.names() == ['/other#2', '(unnamed)']
    tally.clear()
    assert tally.count == 1


@pytest.mark.ros
def test_node_counts_only_publishers_whose_commands_arrive(ros_context, executor) -> None:
    """A node that only advertises ``wheel_torques`` (an idle ``dpf_bag play``, a tool) is
    not a second controller; once it sends commands it is, stamped or not."""
    import rclpy.node
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Float64, Float64MultiArray
    from test_controller_node import MIXED, Probe, path_msg, start_pair

    from dpf_control.bags import cdr
    from dpf_control.core.paths.path import to_poses
    from dpf_control.ros.rosutil import spin_until

    _, ctl = start_pair(ros_context, executor, (0.0, 0.0, 0.0), diagnostics_period=0.1)
    probe = Probe(ros_context, executor)
    probe.speed_pub.publish(Float64(data=0.5))
    probe.path_pub.publish(path_msg(to_poses(MIXED)))
    reports: list[dict[str, object]] = []

    def keep(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(': control'):
                reports.append({'level': status.level[0], 'message': status.message,
                                **{kv.key: kv.value for kv in status.values}})

    listener = rclpy.node.Node('diagnostics_listener', context=ros_context)
    executor.add_node(listener)
    listener.create_subscription(DiagnosticArray, '/diagnostics', keep, 100)
    assert spin_until(executor, lambda: ctl.steps > 100, 20.0)
    idle = rclpy.node.Node('idle_torque_publisher', context=ros_context)
    executor.add_node(idle)
    pub = idle.create_publisher(Float64MultiArray, '/wheel_torques', 10)
    assert spin_until(executor, lambda: ctl.count_publishers('/wheel_torques') == 2, 10.0)
    del reports[:]

    def shared() -> list[dict[str, object]]:   # (a report in flight may predate the match)
        return [r for r in reports if r['torque_topic_publishers'] == '2']

    assert spin_until(executor, lambda: len(shared()) >= 5, 20.0), reports
    assert all(r['torque_publishers'] == '1' and r['level'] != ERROR for r in shared()), \
        reports

    for command in (cdr.encode_wheel_command(0.0, 0.0, 0, 0, '/other_controller#7'),
                    cdr.encode_float64_array((0.0, 0.0))):
        del reports[:]
        calls = [0]

        def second_controller(calls: list[int] = calls, command: bytes = command) -> bool:
            calls[0] += 1
            if calls[0] % 20 == 1:      # now and then: not a flood the executor cannot drain
                pub.publish(command)
            return any(r['level'] == ERROR for r in reports)

        assert spin_until(executor, second_controller, 20.0), reports
        error = next(r for r in reports if r['level'] == ERROR)
        assert error['torque_publishers'] == '2'
        assert str(error['message']).startswith('2 publishers on wheel_torques whose commands')
        del reports[:]      # it stops sending: one sender again from the next report on
        assert spin_until(executor, lambda: bool(reports)
                          and reports[-1]['torque_publishers'] == '1', 20.0), reports
    idle.destroy_publisher(pub)
    assert spin_until(executor, lambda: ctl.count_publishers('/wheel_torques') == 1, 10.0)
    assert spin_until(executor, lambda: ctl._torque_watch is None and len(reports) > 2
                      and reports[-1]['torque_publishers'] == '1', 10.0)
