"""The slippery-floor targets on both engines (README "Traction, wind-up and the envelope"):
mu 0.3, 20 N m motors, arcs of R = 0.6 m at 2 m/s, the controller *not told* the floor
(``traction.mu`` left at 1.0), each law and peer given joint states
(``closed_loop.run(engine=...)``); and from rest, the largest wheel slip speed. Where a target
is not met the case is an ``xfail`` (strict) whose reason gives the measured figure."""

from __future__ import annotations

import numpy as np
import pytest

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.robust import LawConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_sim.params import PlantOptions

pytest.importorskip('mujoco')

ARCS = parse_spec_text('start 0 0 0; line 6; arc 0.6 90; line 3; arc -0.6 90; line 6')
LINE = parse_spec_text('start 0 0 0; line 30')
SLIPPERY = PlantOptions(slip=True, mu=0.3, torque_limit=20.0)
CONTROLLERS = ('adaptive_dob', 'paper', 'regulated_pure_pursuit', 'stanley')
SLIP = 0.05
"""A contact slides faster than this (m/s): slipping (``traction.slip_speed``)."""

_MISSED = {
    ('mujoco', 'adaptive_dob'): 'measured: 0.86 m off after converging (the first arc is '
                                'entered at the speed planned for mu 1; braking on 0.3 takes '
                                'the wheels\' whole grip, so the robot runs wide)',
    ('mujoco', 'paper'): 'measured: 0.85 m off after converging (as the default law)',
    ('native', 'stanley'): 'measured: 1.0 m off after converging, never settles, does not '
                           'stop at the end (Stanley keeps v_d into the R 0.6 arcs: 0.36 m '
                           'off even at mu 1)',
    ('mujoco', 'stanley'): 'measured: 1.0 m off after converging, does not stop at the end '
                           '(as on the native plant)',
}


def _config(name: str, protect: bool = True) -> ControllerConfig:
    if name in ('adaptive_dob', 'paper'):
        return ControllerConfig(torque_limit=20.0, stop_at_end=True, protect=protect,
                                law=LawConfig(law=name))
    return ControllerConfig(torque_limit=20.0, stop_at_end=True, protect=protect, mode=name)


def _targets(trace: closed_loop.Trace) -> dict[str, float]:
    """``settled``: time from which ``|h_1| <= 5 cm`` to the end; ``after``: the largest
    ``|h_1|`` from the first time within 5 cm on; ``slipping``: time with a contact sliding."""
    h = np.abs(trace.h1)
    inside = np.flatnonzero(h <= 0.05)
    outside = np.flatnonzero(h > 0.05)
    settled = np.nan if outside.size and outside[-1] == len(h) - 1 else \
        (trace.t[outside[-1] + 1] if outside.size else 0.0)
    dt = trace.t[1] - trace.t[0]
    return dict(settled=settled, after=h[inside[0]:].max() if inside.size else np.inf,
                finished=float(trace.finished.any()),
                slipping=float((trace.slip_speed() > SLIP).sum() * dt))


def _arcs(engine: str, name: str, protect: bool = True) -> dict[str, float]:
    return _targets(closed_loop.run(ARCS, _config(name, protect), plant_options=SLIPPERY,
                                    desired_speed=2.0, duration=25.0,
                                    initial_pose=(0.0, 0.3, 0.0), engine=engine))


def _case(engine: str, name: str) -> object:
    reason = _MISSED.get((engine, name))
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(engine, name, marks=marks, id=f'{engine}-{name}')


@pytest.mark.parametrize(('engine', 'name'), [_case(e, n) for e in ('native', 'mujoco')
                                              for n in CONTROLLERS])
def test_tight_arcs_on_a_slippery_floor(engine: str, name: str) -> None:
    """Converges and stays within 5 cm to the end, stops at the end, slips under 1 s in all,
    never more than 0.5 m off once within 5 cm."""
    m = _arcs(engine, name)
    assert np.isfinite(m['settled']), m
    assert m['finished'], m
    assert m['slipping'] < 1.0, m
    assert m['after'] < 0.5, m


def test_without_the_protections_the_default_law_slides_off() -> None:
    """The issue's case on the native slip plant: the law on odometry alone never settles
    and slips most of the run."""
    m = _arcs('native', 'adaptive_dob', protect=False)
    assert not np.isfinite(m['settled']) and m['slipping'] > 10.0, m


@pytest.mark.parametrize('engine', ['native', 'mujoco'])
@pytest.mark.parametrize('name', CONTROLLERS)
def test_from_rest_the_wheels_barely_slip(engine: str, name: str) -> None:
    """2 m/s asked from rest at mu 0.3: the largest slip speed of any contact stays under
    0.2 m/s (measured: 0 for the laws, whose speed loop asks under 5 N m; 0.14 native,
    0.19 MuJoCo for the peers' wheel PI, whose torque rises at ``wheel_pi.torque_rate``)."""
    trace = closed_loop.run(LINE, _config(name), plant_options=SLIPPERY, desired_speed=2.0,
                            duration=3.0, engine=engine)
    assert trace.slip_speed().max() < 0.2
    assert trace.v[-1] > 1.9


@pytest.mark.parametrize('name', ['regulated_pure_pursuit', 'stanley'])
def test_from_rest_the_peers_spin_their_wheels_without_traction_control(name: str) -> None:
    """The wheel PI on odometry alone asks the motors' 20 N m from rest: the wheels spin."""
    trace = closed_loop.run(LINE, _config(name, protect=False), plant_options=SLIPPERY,
                            desired_speed=2.0, duration=3.0, engine='mujoco')
    assert trace.slip_speed().max() > 5.0


@pytest.mark.parametrize('engine', ['native', 'mujoco'])
@pytest.mark.parametrize('mu', [0.3, 0.5])
def test_the_floor_is_learned_from_the_first_slip(engine: str, mu: float) -> None:
    """The wheel PI from rest (told mu 1) finds the grip's end: the learned ``mu`` lies
    between :data:`~dpf_control.core.law.traction.LEARN` (0.9) of the floor's and the floor's
    (measured: 0.90 native, 0.96 and 0.99 on MuJoCo, whose loads and sliding force differ a
    little from the model's static ones)."""
    from dpf_control.core.law.traction import LEARN

    trace = closed_loop.run(LINE, _config('regulated_pure_pursuit'), desired_speed=2.0,
                            plant_options=PlantOptions(slip=True, mu=mu, torque_limit=20.0),
                            duration=3.0, engine=engine)
    assert trace.protection is not None and any(p.slipping for p in trace.protection)
    learned = min(p.mu for p in trace.protection)
    assert 0.97 * LEARN * mu <= learned <= mu
