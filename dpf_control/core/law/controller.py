"""Closed-loop controllers: dynamic path following (Type IV) and trajectory tracking (Type I).

Both are plain-float state machines: :meth:`step` takes the measured pose and twist of
base_link and returns wheel torques. No ROS here; the node only converts messages.

Outer loops (section 2.5, PAPER_NOTES): the distance subsystem ``h_1'' + k_d h_1' + k_p h_1 = 0``
and the speed subsystem ``h_2' = k_v (v_d - h_2)`` (eqs. 32-33); Type I places
``e'' + k_d e' + k_p e = 0`` on each axis of the tracking error.

Singular set and direction (the fallback)
-----------------------------------------
``det Phi = r c (d + L) cos(psi)`` with ``psi`` the angle between the heading (``X``, or ``-X``
when driving backwards) and the path tangent: Type IV is singular when the platform faces the
path normal, and ``h_1`` does not encode the direction of travel, so facing backwards it would
follow the path the wrong way. The follower therefore runs one of two regimes:

- ``follow``: the paper's Type IV law, used while ``cos(psi) >= cos(follow_exit_angle)``. To
  keep the approach off the singular set, the distance fed to the outer loop is limited to
  ``h_max = k_d |v_d| sin(approach_angle) / k_p``, which bounds the steady approach angle (it
  is inactive whenever ``|h_1| < h_max``, so the paper's linear response is unchanged there).
- ``align``: entered when the heading leaves that cone, left when
  ``cos(psi) >= cos(follow_enter_angle)`` (hysteresis). It decouples the non-singular outputs
  ``(phi, v)`` (``det = -2 c^2 b``, never zero) and steers the heading to the approach direction
  ``theta_path - approach_angle * tanh(h_1 / approach_distance)`` with
  ``phi'' + k_heading_d phi' + k_heading_p (phi - phi_d) = 0``, while the speed reference is
  scaled by ``max(cos psi, 0)`` (it turns in place when facing away).

Torques are scaled down together (direction kept) to ``torque_limit``; a non-finite result is
replaced by zero torque and reported.

Speed plan (``speed_plan``, :mod:`dpf_control.core.law.speed_plan`): in ``follow`` the speed
reference is ``min(|v_d|, v_lim(s))`` at the current progress, ``v_lim`` the torque-limited profile
of the path (planned once per path and configuration, looked up per step), tracked with the
feedforward of its rate ``d/dt v_ref`` added to the speed loop (and, when faster than ``v_lim``
with ``v_d`` below it, the speed loop's ``v'`` at most that plan-tracking one); where ``v_lim`` is
above both ``|v_d|`` and the speed the law is the paper's unchanged. In ``align`` the capped
reference is scaled by ``cos psi`` as before.
The plan is made when the path arrives or a setting it depends on changes (:func:`plan_key`);
a caller that plans elsewhere (the node's path worker, :func:`prepare_plan`) hands it in with
:meth:`Controller.set_path` or :meth:`Controller.use_plan`, and the plan in use is kept until
then (``configure(..., replan=False)``).
Re-acquisition: when the robot is moved under the controller (``P_o`` jumps by more than
``relocate_distance`` between two steps), when time goes backwards (a restarted simulator) and
after a mode switch (:class:`~dpf_control.core.law.relocation.RelocationWatch`), the current
segment is chosen afresh as the one nearest to ``P_l`` and trajectory tracking's reference
restarts at ``P_l``'s arc length there (:meth:`Controller.relocate`).
Trajectory tracking limits its forward acceleration so that ``|v|`` stays within ``max_speed``
(path following's speed loop never asks for more than ``|v_d| <= max_speed``).
Robust and adaptive laws (``config.law``, :mod:`dpf_control.core.law.robust`): with ``law =
'paper'`` the follower is exactly the above. Otherwise the follow regime adds the law's corrections
to ``(w_1, w_2)`` (integral action, or the disturbance observers' ``-d^``) before the decoupling,
the align regime to ``w_2``, and the adaptive laws replace the computed torque by
``Y(u, nu) theta^`` in every regime, with ``theta^`` estimated each step from the torques sent
(:func:`~dpf_control.core.law.robust.adapt`). Observers and estimates are frozen while the torques
are scaled to the limit, kept across a new path or law, and restarted at the next measurement.

End of path (``stop_at_end``): on the last segment the speed loop is replaced, when it asks
for less, by ``v' = k_stop s_rem - 2 sqrt(k_stop) v`` (``s_rem`` the arc length left), a
critically damped stop at the last point without overshoot.

The arithmetic of a step is :mod:`dpf_control.core.law.control_step` (regimes, outer loops,
decoupling, torques) on :mod:`dpf_control.core.law.decoupling` and
:mod:`dpf_control.core.law.robust`, called here with floats; the batch core
(:class:`~dpf_control.core.law.batch_controller.BatchController`) calls the same functions with
arrays. This class keeps the path lookups, re-acquisition and the state between steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

from dpf_control.core.law import robust
from dpf_control.core.law import traction as tr
from dpf_control.core.law.control_step import (
    Motion,
    PathFrame,
    Regimes,
    SpeedTarget,
    desired_speed,
    follow_accelerations,
    follow_regime,
    loop_constants,
    torques,
    track_accelerations,
)
from dpf_control.core.law.decoupling import (
    SOLVE_TOL,
    SingularError,
    reference_point,
    solve2_terms,
)
from dpf_control.core.law.envelope import BRAKE_GAIN, REST_SPEED, RunawayWatch
from dpf_control.core.law.regime import Regime
from dpf_control.core.law.relocation import RelocationWatch
from dpf_control.core.law.robust import FLOAT_OPS, LawConfig, LawState
from dpf_control.core.law.speed_plan import SpeedPlan, TorqueModel, plan_speed
from dpf_control.core.law.traction import TractionConfig
from dpf_control.core.param_spec import check_fields, spec_field
from dpf_control.core.paths.geometry import MAX_COORDINATE
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.peers.velocity_params import VelocityParams
from dpf_sim.params import RobotParams

ReferencePoint = tuple[Any, ...]
"""``P_l`` and its derivatives, :func:`~dpf_control.core.law.decoupling.reference_point`."""

_FOLLOW, _ALIGN, _TRACKING = Regime.FOLLOW, Regime.ALIGN, Regime.TRACKING
# (a module global is read far faster than an enumeration's member: the step uses these)
_FOLLOWING, _ALIGNING = Regimes(True, True, False), Regimes(False, False, True)
_new = tuple.__new__

MODES = ('path_following', 'trajectory_tracking')
VELOCITY_MODES = ('regulated_pure_pursuit', 'stanley', 'mppi')
"""Velocity-level peers (:mod:`dpf_control.core.peers.velocity`): same interface, not run by this
class."""


SENT_KEPT = 4
"""With joint states: the applied torque is compared with the last this many commands (a
plant that applies its commands up to three periods late is not short of them)."""
OVERSPEED_GAIN = 4.0
"""With joint states: faster than the (traction) plan allows, the speed loop brakes at least
at ``v' = -OVERSPEED_GAIN (|v| - v_lim)`` (1/s; the torque limit bounds it), braking before
steering where the torques saturate (a robot too fast for the floor slows first)."""

GAIN_MAX = 1e4
"""Upper bound of every gain (a node parameter's range)."""


@dataclass(frozen=True)
class Gains:
    """Outer-loop gains (defaults from PAPER_NOTES: poles -0.5 and -2, ``k_v = 1``, no bound on
    the speed loop's demand); ``gains: auto`` derives them from the robot
    (:mod:`dpf_control.core.law.gains`)."""

    k_p: float = spec_field(1.0, 'distance loop stiffness (1/s^2)', 0.0, GAIN_MAX, open_low=True)
    k_d: float = spec_field(2.5, 'distance loop damping (1/s)', 0.0, GAIN_MAX, open_low=True)
    k_v: float = spec_field(1.0, 'speed loop gain (1/s)', 0.0, GAIN_MAX, open_low=True)
    k_heading_p: float = spec_field(4.0, 'heading loop stiffness of the align regime (1/s^2)',
                                    0.0, GAIN_MAX, open_low=True)
    k_heading_d: float = spec_field(4.0, 'heading loop damping of the align regime (1/s)',
                                    0.0, GAIN_MAX, open_low=True)
    k_stop: float = spec_field(1.0, 'end-of-path stop stiffness (1/s^2)', 0.0, GAIN_MAX,
                               open_low=True)
    speed_accel_max: float = spec_field(math.inf, 'largest acceleration the speed loop asks '
                                        'for, k_v (v_ref - v) bounded (m/s^2; .inf: none, the '
                                        "paper's)", 0.0, math.inf, open_low=True)
    distance_accel_max: float = spec_field(math.inf, 'largest k_p |h_1| of the distance loop: '
                                           'beyond it k_p and k_d are scheduled down (the '
                                           'damping ratio kept) (m/s^2; .inf: none, the '
                                           "paper's)", 0.0, math.inf, open_low=True)

    def __post_init__(self) -> None:
        check_fields(self, 'gain ')


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller needs; validated on construction (``ValueError``): the
    ranges of the fields' specs (:func:`~dpf_control.core.param_spec.spec_field`), then what
    they cannot say."""

    mode: str = 'path_following'
    gains: Gains = field(default_factory=Gains)
    L: float = spec_field(0.0, 'P_l ahead of P_c on the X axis (m); L = -d is singular; L > -d '
                          'drives forwards, L < -d backwards', -10.0, 10.0)
    model: RobotParams = field(default_factory=RobotParams)
    torque_limit: float = spec_field(200.0, 'per-wheel torque limit (N m; .inf: none); both '
                                     'are scaled together', 0.0, math.inf, open_low=True)
    max_speed: float = spec_field(6.0, '|desired speed| is clamped to this (m/s)', 0.0, 100.0,
                                  open_low=True)
    stop_at_end: bool = spec_field(True, 'decelerate to rest at the last point of the path')
    follow_enter_angle: float = math.radians(70.0)
    follow_exit_angle: float = math.radians(80.0)
    approach_angle: float = math.radians(45.0)
    approach_distance: float = spec_field(1.0, 'distance scale of the approach angle (m)', 0.0,
                                          1e3, open_low=True)
    speed_plan: bool = spec_field(True, 'limit the speed along the path to what torque_limit '
                                  'can deliver')
    speed_plan_margin: float = spec_field(0.7, 'fraction of torque_limit the planned motion '
                                          'may use', 0.0, 1.0, open_low=True)
    speed_plan_resolution: float = spec_field(0.05, 'grid spacing of the speed plan along the '
                                              'path (m)', 0.0, 10.0, open_low=True)
    relocate_distance: float = spec_field(1.0, 'a jump of base_link by more than this between '
                                          'two odometry messages re-acquires the path where '
                                          'the robot is (m)', 0.0, 1e6, open_low=True)
    velocity: VelocityParams = field(default_factory=VelocityParams)
    law: LawConfig = field(default_factory=LawConfig)
    traction: TractionConfig = field(default_factory=TractionConfig)
    protect: bool = spec_field(True, 'with joint states: traction control, slip detection, '
                               'anti-windup on the applied torque, the motion envelope and '
                               'the odometry checks (false: the law as without joint states)')
    runaway_distance: float = spec_field(1.0, 'with joint states: off a path it had converged '
                                         'to by more than this and moving away (m), the robot '
                                         'brakes to rest and re-acquires the path', 0.0, 1e6,
                                         open_low=True)

    def __post_init__(self) -> None:
        if self.mode not in MODES + VELOCITY_MODES:
            raise ValueError(f'mode must be one of {MODES + VELOCITY_MODES}, got {self.mode!r}')
        check_fields(self)
        for name in ('follow_enter_angle', 'follow_exit_angle', 'approach_angle'):
            object.__setattr__(self, name, float(getattr(self, name)))
        if abs(self.lead) < 1e-3:
            raise ValueError(
                f'L = {self.L} puts P_l on P_o (L = -d = {-self.model.d}): the decoupling '
                'matrix is singular there (paper section 2.3); choose L > -d (forward) '
                'or L < -d (reverse)')
        if not 0.0 < self.follow_enter_angle < self.follow_exit_angle < math.pi / 2:
            raise ValueError('need 0 < follow_enter_angle < follow_exit_angle < pi/2 (rad)')
        if not 0.0 < self.approach_angle < self.follow_enter_angle:
            raise ValueError('need 0 < approach_angle < follow_enter_angle (rad)')
        object.__setattr__(self, 'speed_plan', bool(self.speed_plan))
        object.__setattr__(self, 'stop_at_end', bool(self.stop_at_end))
        object.__setattr__(self, 'protect', bool(self.protect))

    @property
    def lead(self) -> float:
        """``d + L``: how far ``P_l`` lies ahead of base_link ``P_o`` on its X axis (m; negative
        behind it, for reverse motion)."""
        return self.model.d + self.L

    @property
    def direction(self) -> int:
        """+1 when ``P_l`` leads (``L > -d``, forward motion), -1 for reverse (``L < -d``)."""
        return 1 if self.lead > 0.0 else -1

    def with_values(self, **values: Any) -> ControllerConfig:
        return replace(self, **values)

    def torque_model(self, traction: bool = False) -> TorqueModel:
        """What :func:`~dpf_control.core.law.speed_plan.plan_speed` needs of this
        configuration; ``traction``: with the floor's ``traction.mu`` (the plan of a step
        given joint states), else the motors' limit alone."""
        return TorqueModel(self.model, self.lead, self.torque_limit, self.speed_plan_margin,
                           self.max_speed, mu=self.traction.mu if traction else math.inf)


class PlanKey(NamedTuple):
    """What a speed plan was made for: the path and the settings it depends on."""

    path: GeometricPath
    model: RobotParams
    L: float
    torque_limit: float
    margin: float
    max_speed: float
    resolution: float
    mu: float


class PreparedPlan(NamedTuple):
    """A speed plan and what it was made for (:func:`plan_key`); ``traction``: the plan with
    the floor's ``traction.mu`` as well (``protect``: the steps given joint states use it)."""

    key: PlanKey
    plan: SpeedPlan
    traction: SpeedPlan | None = None


def plan_key(path: GeometricPath, config: ControllerConfig) -> PlanKey | None:
    """What the speed plan of ``config`` on ``path`` depends on; ``None`` when there is none
    (the plan off, or a mode other than path following)."""
    if not config.speed_plan or config.mode != 'path_following':
        return None
    return PlanKey(path, config.model, config.L, config.torque_limit, config.speed_plan_margin,
                   config.max_speed, config.speed_plan_resolution,
                   config.traction.mu if config.protect else math.inf)


def prepare_plan(path: GeometricPath, config: ControllerConfig) -> PreparedPlan | None:
    """The speed plan of ``config`` on ``path`` with its key (``None``: no plan); the slow
    part of taking a path up (10^5 segments take seconds), which a node runs off the thread
    that answers odometry."""
    key = plan_key(path, config)
    if key is None:
        return None
    resolution = config.speed_plan_resolution
    traction = None
    if config.protect:
        traction = plan_speed(path, config.torque_model(traction=True), resolution)
    return PreparedPlan(key, plan_speed(path, config.torque_model(), resolution), traction)


def speed_plan_for(path: GeometricPath, config: ControllerConfig, traction: bool = False
                   ) -> SpeedPlan | None:
    """The speed plan the controller uses on ``path`` (None: no plan, path following only);
    ``traction``: the one of the steps given joint states (with ``traction.mu``)."""
    prepared = prepare_plan(path, config)
    if prepared is None:
        return None
    return prepared.traction if traction else prepared.plan


class ControlOutput(NamedTuple):
    """One control step: torques and what a person or a tool wants to see of it."""

    tau_r: float
    tau_l: float
    segment: int
    h1: float             # signed distance of P_l (left positive) or tracking error norm
    h1_dot: float
    speed_error: float    # speed reference (v_d, or the speed plan where lower) - actual
    det_phi: float        # determinant of the decoupling matrix in use
    regime: Regime        # what the step did (every regime of every mode: Regime)
    finished: bool        # at rest at the end of the path
    saturated: bool       # torques were scaled to the limit
    x_ref: float = math.nan   # Type I reference point (nan for path following)
    y_ref: float = math.nan


class Protection(NamedTuple):
    """What the protections of a controller given joint states did (README "Traction,
    wind-up and the envelope"): for ``~/state`` and ``/diagnostics``."""

    guarded: bool = False
    """The last step had joint states (the protections ran)."""
    slipping: bool = False
    slip_for: float = 0.0
    """How long the current slip lasts (s)."""
    slip_time: float = 0.0
    """Total time a wheel slipped (s)."""
    slip_speed: float = 0.0
    """The largest slip speed of the last step (m/s)."""
    mu: float = math.nan
    """The learned friction coefficient of the floor."""
    held: bool = False
    """The observers and estimates were held in the last step."""
    held_for: float = 0.0
    """For how long (s)."""
    at_bounds: tuple[str, ...] = ()
    """The estimates at a bound of their box."""
    braking: bool = False
    """Braking to rest after a runaway."""
    runaways: int = 0

    def values(self) -> dict[str, float]:
        """The numbers for ``~/state`` (``traction.*``, ``law.*``, ``envelope.*``)."""
        if not self.guarded:
            return {}
        return {'traction.slipping': float(self.slipping), 'traction.slip_for': self.slip_for,
                'traction.slip_time': self.slip_time, 'traction.slip_speed': self.slip_speed,
                'traction.mu': self.mu, 'law.held': float(self.held),
                'law.held_for': self.held_for, 'law.at_bounds': float(len(self.at_bounds)),
                'envelope.braking': float(self.braking), 'envelope.runaways': float(self.runaways)}


def output_without_control(segment: int | None, inputs: tuple[float, ...]) -> ControlOutput | None:
    """Zero torque where no control step is taken, else ``None``: no path yet (``segment``
    ``None``: regime ``IDLE``) or a non-finite input (regime ``INVALID``, NaN errors)."""
    if segment is None:
        return ControlOutput(0.0, 0.0, -1, 0.0, 0.0, 0.0, 0.0, Regime.IDLE, False, False)
    if not all(map(math.isfinite, inputs)):
        return ControlOutput(0.0, 0.0, segment, math.nan, math.nan, math.nan, math.nan,
                             Regime.INVALID, False, False)
    return None


class Controller:
    """Path follower (Type IV with the fallback above) or trajectory tracker (Type I); a
    :class:`~dpf_control.core.modes.PathController`."""

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config or ControllerConfig()
        self.path: GeometricPath | None = None
        self.segment = 0
        self.regime = _FOLLOW
        self._s_ref = 0.0        # Type I reference arc length
        self._t_last: float | None = None
        self._plan: SpeedPlan | None = None
        self._traction_plan: SpeedPlan | None = None
        self._plan_key: PlanKey | None = None
        self._watch = RelocationWatch()
        self.relocations = 0
        """Times the path was re-acquired where the robot is (see :meth:`relocate`)."""
        self.relocation_reason = ''
        """Why the last re-acquisition happened (for the node's log)."""
        self.law_state = LawState(self.config.model)
        self._loop = loop_constants(lambda fn: fn(self.config))
        # the protections of a step given joint states (README "Traction, wind-up and the
        # envelope"); the step without them is the law as it always was
        self._traction = tr.TractionState(self.config.traction.mu)
        self._runaway = RunawayWatch(self.config.runaway_distance)
        self._guarded = False       # the last step had joint states
        self._restart: str | None = None   # restart the law from the model at the next step
        self._braking = False
        self._held_for = 0.0
        self._hold = False          # the last guarded step held the law
        self._limit: float | None = None     # this step's traction limit (guarded steps)
        self._envelope: float | None = None  # this step's period for the speed envelope
        self._plan_scale = 1.0      # the learned mu over traction.mu (guarded steps)
        self._last_tau = (0.0, 0.0)  # the torques of the last guarded step
        self._sent: tuple[tuple[float, float], ...] = ((0.0, 0.0),)   # newest first
        self._law_setup()

    def _law_setup(self) -> None:
        cfg = self.config
        law, model = cfg.law, cfg.model
        self._law = law
        # the law's parts, looked up once (the step is on the hot path)
        self._robust = law.law != 'paper'
        self._adaptive, self._dob, self._integral = law.adaptive, law.uses_dob, law.uses_integral
        self._bounds = robust.theta_bounds(law, model)
        self._k = robust.adapt_constants(lambda fn: fn(law, model))
        self._held = False          # last torques scaled to the limit
        self._tk = tr.traction_constants(lambda fn: fn(cfg))
        self._nominal = robust.nominal_theta(model)
        wheel = min(cfg.torque_limit, tr.traction_torque(model, cfg.traction.mu))
        self._d_max = robust.observer_bounds(model, cfg.lead, wheel)
        self._runaway.distance = cfg.runaway_distance

    @staticmethod
    def lead_for(config: ControllerConfig) -> float:
        """Distance ahead of base_link of the point the law puts on the path: ``P_l``."""
        return config.lead

    @property
    def lead(self) -> float:
        return self.config.lead

    def law_estimates(self) -> dict[str, float]:
        """The law's estimates and their bounds (for ``~/state``): ``theta.<name>`` with
        ``.min``/``.max``, and the observers' disturbances ``dob.h1``/``dob.v`` (m/s^2)."""
        out: dict[str, float] = {}
        st = self.law_state
        low, high = self._bounds
        for name, value, lo, hi in zip(robust.PARAM_NAMES, st.theta, low, high, strict=True):
            out[f'theta.{name}'] = float(value)
            out[f'theta.{name}.min'] = lo
            out[f'theta.{name}.max'] = hi
        out['dob.h1'], out['dob.v'] = float(st.d1), float(st.d2)
        out['integral.h1'], out['integral.v'] = float(st.i1), float(st.i2)
        return out

    # --- configuration -------------------------------------------------------------------------
    def configure(self, config: ControllerConfig, *, replan: bool = True) -> None:
        """Replace the configuration (validated already by ``ControllerConfig``).

        A new ``mode`` takes over where the robot is: the next step re-acquires the path
        (:meth:`relocate`), so trajectory tracking's reference starts at the robot's progress.
        The law's state is kept (a law switch starts from the estimates so far, so the torque
        does not jump); a new model restarts the adaptive estimates at it.
        :meth:`set_path` keeps it too. A setting the speed plan depends on plans anew, or with
        ``replan`` false keeps the plan in use until :meth:`use_plan` hands in the new one
        (:attr:`plan_stale` meanwhile; a plan switched off is dropped at once).
        """
        old = self.config
        if config.mode != old.mode and self.path is not None:
            self._watch.pending = f'mode {old.mode} -> {config.mode}'
        self.config = config
        self._loop = loop_constants(lambda fn: fn(config))
        if config.model != old.model:
            self.law_state.theta = robust.nominal_theta(config.model)
        if config.traction.mu != old.traction.mu:
            self._traction.mu = min(self._traction.mu, config.traction.mu) \
                if self._traction.slip_time else config.traction.mu
        held = self._held
        self._law_setup()
        self._held = held
        if config.law.law != old.law.law:
            # the observers and filters restart at the next measurement (no update from state
            # that the previous law did not keep up to date)
            self._held = True
            self.law_state.primed = False
        if self.path is not None:
            if replan:
                self._replan()
            elif plan_key(self.path, config) is None:
                self._install(None)

    @property
    def speed_plan(self) -> SpeedPlan | None:
        """The current speed plan (None when off or without a path)."""
        return self._plan

    @property
    def plan_stale(self) -> bool:
        """The plan in use was made for other settings (``configure(..., replan=False)``)."""
        return self.path is not None and plan_key(self.path, self.config) != self._plan_key

    def _install(self, prepared: PreparedPlan | None) -> None:
        if prepared is None:
            self._plan_key = self._plan = self._traction_plan = None
        else:
            self._plan_key, self._plan, self._traction_plan = prepared

    def _replan(self) -> None:
        """Recompute the speed plan if the path or anything it depends on changed."""
        assert self.path is not None
        if plan_key(self.path, self.config) != self._plan_key:
            self._install(prepare_plan(self.path, self.config))

    def use_plan(self, prepared: PreparedPlan) -> bool:
        """Take a plan made elsewhere (:func:`prepare_plan`) if it is the one the path and
        the settings in use need; returns whether it was taken."""
        if self.path is None or prepared.key != plan_key(self.path, self.config):
            return False
        self._install(prepared)
        return True

    def set_path(self, path: GeometricPath, x_o: float, y_o: float, phi: float,
                 plan: PreparedPlan | None = None) -> None:
        """Take a new path; the current segment is where ``P_l`` takes it up (``acquire``).

        Trajectory tracking restarts its reference at the path's start (``t_0`` = now). The
        speed plan is ``plan`` when it was made for this path and configuration, else made
        here.
        """
        e = self.config.lead
        index, _ = path.acquire(x_o + e * math.cos(phi), y_o + e * math.sin(phi), heading=phi,
                                direction=self.config.direction)
        self.path = path
        self.segment = index
        self.regime = _FOLLOW
        self._s_ref = 0.0
        self._t_last = None
        if plan is None or not self.use_plan(plan):
            self._replan()
        self._watch.anchor(x_o, y_o)

    def relocate(self, x_o: float, y_o: float, phi: float, reason: str = '') -> None:
        """Re-acquire the path where the robot is: the segment where ``P_l`` takes it up
        (:meth:`GeometricPath.acquire` over the whole path: near ``P_l``, pointing the way the
        robot travels, the earliest such), followed on in the path's direction; trajectory
        tracking's reference restarts at the arc length of ``P_l``'s projection there
        (``t_0`` = now).

        :meth:`step` calls it when the robot was moved (``P_o`` jumped by more than
        ``relocate_distance`` between two steps: a reset, a new initial pose, another
        simulator), when time went backwards (a restarted simulator), and after a mode switch.
        """
        path = self.path
        if path is None:
            return
        e = self.config.lead
        index, proj = path.acquire(x_o + e * math.cos(phi), y_o + e * math.sin(phi),
                                   heading=phi, direction=self.config.direction)
        self.segment = index
        self.regime = _FOLLOW
        self._s_ref = min(path.length, max(0.0, path.global_s(index, proj)))
        self._t_last = None
        self._watch.anchor(x_o, y_o)
        self.relocations += 1
        self.relocation_reason = reason
        # the motion since the last step was not the plant's doing: the law's filters and
        # observers restart at this measurement (as after a law switch), the estimates stay
        # (given joint states: they restart from the model too)
        self._held = True
        self.law_state.primed = False
        if self._guarded:
            self._restart_law()
        self._runaway.reset()

    def _restart_law(self) -> None:
        """The law from the model: estimates, observers and integrals; filters at the next
        measurement (a relocation, a non-finite input, a time jump, a runaway)."""
        self.law_state.reset(self.config.model)
        self._held = True
        self._traction.restart()
        self._restart = None

    # --- the control step ----------------------------------------------------------------------
    def step(self, t: float, x_o: float, y_o: float, phi: float, v: float, w: float,
             v_desired: float, wheels: tr.Wheels | None = None) -> ControlOutput:
        """Torques for the base_link pose ``(x_o, y_o, phi)``, speed ``v``, yaw rate ``w``.

        ``v_desired`` is clamped to ``+-max_speed``; its sign must match the direction set by
        ``L`` (a mismatch is treated as 0: the platform stops on the path). A jump of the
        pose or a time ``t`` before the previous one first re-acquires the path
        (:meth:`relocate`). ``wheels``: the joint states of the step (the wheels' own rates
        and applied torques, the odometry's lateral speed); with them, and ``protect``, the
        step runs the protections (:meth:`_guarded_step`), without them it is the law alone.
        """
        if wheels is not None and self.config.protect:
            return self._guarded_step(t, x_o, y_o, phi, v, w, v_desired, wheels)
        self._guarded = False
        cfg = self.config
        skip = output_without_control(None if self.path is None else self.segment,
                                      (t, x_o, y_o, phi, v, w, v_desired))
        if skip is not None:
            return skip
        v_d = desired_speed(self._loop, v_desired, FLOAT_OPS)
        reason = self._watch.due(t, self._t_last, x_o, y_o, cfg.relocate_distance)
        if reason is not None:
            self.relocate(x_o, y_o, phi, reason)
        k = self._loop
        cs, sn = math.cos(phi), math.sin(phi)
        kin = reference_point(x_o, y_o, cs, sn, v, w, k.e, k.half_r, k.ec)
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        if self._adaptive:
            robust.adapt(self.law_state, self._k, FLOAT_OPS, dt, v, w, self._held)
        try:
            if cfg.mode == 'trajectory_tracking':
                return self._track(kin, v, w, v_d, dt)
            return self._follow(kin, phi, cs, sn, v, w, v_d, dt)
        except SingularError:
            # unreachable by design (see the module docstring); zero torque, never NaN
            return ControlOutput(0.0, 0.0, self.segment, math.nan, math.nan, math.nan, 0.0,
                                 Regime.SINGULAR, False, True)

    # --- the step given joint states: the protections ------------------------------------------
    def _guarded_step(self, t: float, x_o: float, y_o: float, phi: float, v: float, w: float,
                      v_desired: float, wheels: tr.Wheels | None) -> ControlOutput:
        """:meth:`step` with the protections (README "Traction, wind-up and the envelope"):

        - a state beyond the path limits counts as non-finite (zero torque); the law then
          restarts from the model, as after a relocation or a step more than ``law.max_gap``
          after the last;
        - slip from the wheels (:func:`traction.observe`): the learned ``mu`` bounds the
          torques (:func:`traction.wheel_limit`) and scales the speed plan;
        - the observers and estimates hold while a wheel slips, while the applied torque is
          short of the command (:func:`traction.effort_short`) or the torques were scaled to
          the limit, and meanwhile leak back to the model (``law.leak_time``); the
          disturbance estimates stay within what the torque budget could produce;
        - the speed envelope on the torques; a runaway brakes to rest and re-acquires.
        """
        self._guarded = True
        if self.path is None:
            return output_without_control(None, ())   # type: ignore[return-value]  # None: IDLE
        cfg, law = self.config, self._law
        skip = output_without_control(self.segment, (t, x_o, y_o, phi, v, w, v_desired))
        if skip is None and not (abs(x_o) <= MAX_COORDINATE and abs(y_o) <= MAX_COORDINATE):
            skip = output_without_control(self.segment, (math.nan,))
        if skip is not None:
            self._restart = 'a non-finite input'
            return skip
        if wheels is not None and not all(map(math.isfinite, wheels)):
            wheels = None   # the odometry alone this step
        reason = self._watch.due(t, self._t_last, x_o, y_o, cfg.relocate_distance)
        if reason is not None:
            self.relocate(x_o, y_o, phi, reason)
        v_d = desired_speed(self._loop, v_desired, FLOAT_OPS)
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        if dt > law.max_gap:
            self._restart = f'{dt:.3f} s since the last step'
        if self._restart is not None:
            self._restart_law()
        trs = self._traction
        slipping = False
        if wheels is not None:
            slipping = tr.observe(trs, self._tk, FLOAT_OPS, dt, v, w, wheels)
        else:
            trs.restart()
        hold = self._held or slipping or self.law_state.primed is False
        if self._robust and wheels is not None and not hold:
            hold = tr.effort_short(FLOAT_OPS, wheels, self._sent, law.effort_tolerance,
                                   law.effort_fraction)
        self._held_for = self._held_for + dt if hold else 0.0
        self._hold = hold
        if hold and self._robust and dt > 0.0:
            robust.leak(self.law_state, self._nominal, FLOAT_OPS, min(1.0, dt / law.leak_time),
                        True)
        tk = self._tk
        carried = (tk.backoff if trs.slipping else 1.0) * trs.mu * tk.r * tk.n_min
        self._limit = tk.torque_limit if carried > tk.torque_limit else carried   # wheel_limit
        self._envelope = dt
        scale = trs.mu / tk.mu                                                  # plan_factor
        self._plan_scale = 1.0 if scale > 1.0 else scale
        self._held = hold
        try:
            if self._braking:
                self._t_last = t
                return self._ramp(self._brake(x_o, y_o, phi, v, w), dt)
            k = self._loop
            cs, sn = math.cos(phi), math.sin(phi)
            kin = reference_point(x_o, y_o, cs, sn, v, w, k.e, k.half_r, k.ec)
            self._t_last = t
            if self._adaptive:
                robust.adapt(self.law_state, self._k, FLOAT_OPS, dt, v, w, hold)
            try:
                if cfg.mode == 'trajectory_tracking':
                    out = self._track(kin, v, w, v_d, dt)
                else:
                    out = self._follow(kin, phi, cs, sn, v, w, v_d, dt)
            except SingularError:
                return ControlOutput(0.0, 0.0, self.segment, math.nan, math.nan, math.nan, 0.0,
                                     Regime.SINGULAR, False, True)
            if self._dob:
                ls, (d1_max, d2_max) = self.law_state, self._d_max
                if not (-d1_max <= ls.d1 <= d1_max and -d2_max <= ls.d2 <= d2_max):
                    robust.project(ls, FLOAT_OPS, d1_max, d2_max)
            out = self._ramp(out, dt)
            if out.regime is _FOLLOW and self._runaway.update(out.h1, out.h1_dot, dt):
                self._braking = True
                self._restart_law()
            return out
        finally:
            self._limit = self._envelope = None

    def _ramp(self, out: ControlOutput, dt: float) -> ControlOutput:
        """The torques of ``out`` rising at most ``traction.torque_rate`` (:func:`tr.ramp`);
        cut, they count as saturated (the law holds next step)."""
        tau_r, tau_l = out.tau_r, out.tau_l
        if self._tk.rate != math.inf:
            last_r, last_l = self._last_tau
            tau_r, tau_l = tr.ramp(self._tk, FLOAT_OPS, tau_r, tau_l, last_r, last_l, dt,
                                   self._traction.carried)
        self._last_tau = (tau_r, tau_l)
        self._sent = ((tau_r, tau_l), *self._sent[:SENT_KEPT - 1])
        if tau_r == out.tau_r and tau_l == out.tau_l:
            return out
        if self._robust:
            self.law_state.tau = (tau_r, tau_l)
        self._held = True
        return out._replace(tau_r=tau_r, tau_l=tau_l, saturated=True)

    def _traction_lookup(self, s: float) -> tuple[float, float] | None:
        """``(v_lim, u)`` of the traction plan at ``s`` on the current segment, scaled to the
        learned ``mu`` (``v_lim^2`` and ``u`` by :attr:`_plan_scale`; without a binding plan,
        ``max_speed`` so scaled), or ``None`` where nothing binds."""
        plan, f = self._traction_plan, self._plan_scale
        if plan is not None and plan.binds:
            v_lim, u = plan.lookup(self.segment, s)
        elif f < 1.0:
            v_lim, u = self.config.max_speed, 0.0
        else:
            return None
        if f < 1.0:
            return math.sqrt(f) * v_lim, f * u
        return v_lim, u

    def _brake(self, x_o: float, y_o: float, phi: float, v: float, w: float) -> ControlOutput:
        """A runaway: brake to rest (``v' = -BRAKE_GAIN v``, ``w' = -BRAKE_GAIN w``, the
        model's computed torque within the limit); at rest the path is re-acquired where the
        robot is and the law starts from the model."""
        k, path = self._loop, self.path
        assert path is not None
        e = k.e
        segment, proj = path.locate(x_o + e * math.cos(phi), y_o + e * math.sin(phi),
                                    self.segment)
        if abs(v) < REST_SPEED and abs(w) < REST_SPEED:
            self._braking = False
            self.relocate(x_o, y_o, phi, 'at rest after a runaway from the path (the law '
                          'restarted from the model)')
            segment = self.segment
        u0, u1, det = solve2_terms(k.half_r, k.half_r, k.c, -k.c, -BRAKE_GAIN * v,
                                   -BRAKE_GAIN * w, SOLVE_TOL)
        tau_r, tau_l, saturated, _ = torques(k, FLOAT_OPS, u0, u1, v, w, False, None, None,
                                             limit=self._limit)
        self.law_state.tau = (tau_r, tau_l)
        return ControlOutput(tau_r, tau_l, segment, proj.distance, math.nan, -v, det,
                             Regime.BRAKE, False, saturated)

    def protection(self) -> Protection:
        """What the protections did in the last step (:class:`Protection`)."""
        if not self._guarded:
            return Protection()
        trs = self._traction
        at = robust.at_bounds(self.law_state.theta, *self._bounds) if self._adaptive else ()
        return Protection(True, bool(trs.slipping), trs.slip_for, trs.slip_time, trs.speed,
                          trs.mu, self._hold, self._held_for, at, self._braking,
                          self._runaway.runaways)

    def _finish(self, u0: float, u1: float, v: float, w: float, segment: int, h1: float,
                h1_dot: float, speed_error: float, det: float, finished: bool,
                x_ref: float = math.nan, y_ref: float = math.nan) -> ControlOutput:
        tau_r, tau_l, saturated, _ = torques(self._loop, FLOAT_OPS, u0, u1, v, w,
                                             self._adaptive, self.law_state, self._k,
                                             limit=self._limit, envelope=self._envelope,
                                             brake_first=self._guarded)
        if self._robust:
            self.law_state.tau = (tau_r, tau_l)
            self._held = saturated
        return _new(ControlOutput, (tau_r, tau_l, segment, h1, h1_dot, speed_error, det,
                                    self.regime, finished, saturated, x_ref, y_ref))

    def _follow(self, kin: ReferencePoint, phi: float, cs: float, sn: float, v: float, w: float,
                v_d: float, dt: float) -> ControlOutput:
        k, path = self._loop, self.path
        assert path is not None
        x_l, y_l = kin[0], kin[1]
        before = (self.segment, self.regime)
        self.segment, proj = path.locate(x_l, y_l, self.segment)
        tx, ty = proj.tangent
        nx, ny = proj.normal
        h, kappa = proj.distance, proj.curvature
        align = k.direction * (tx * cs + ty * sn)  # cos(psi)
        follow = follow_regime(k, self.regime is _FOLLOW, align, kappa, h, FLOAT_OPS)
        self.regime = _FOLLOW if follow else _ALIGN
        stopping = self.config.stop_at_end and self.segment == len(path.segments) - 1
        remaining = path.segments[-1].length - proj.s
        if self._guarded:
            look = self._traction_lookup(proj.s)
        else:
            plan = self._plan
            look = plan.lookup(self.segment, proj.s) if plan is not None and plan.binds else None
        law = None
        if self._robust:
            law = (self.law_state, self._law, dt, self._held,
                   before != (self.segment, _FOLLOW), self._integral, self._dob)
        # (tuple.__new__ makes a NamedTuple at a third of its own __new__'s cost)
        u0, u1, det, h_dot, v_ref = follow_accelerations(
            k, FLOAT_OPS, regimes=_FOLLOWING if follow else _ALIGNING, point=kin,
            motion=_new(Motion, (phi, v, w, align)),
            frame=_new(PathFrame, (h, kappa, tx, ty, nx, ny)),
            speed=_new(SpeedTarget, (v_d, look, stopping, remaining,
                                     OVERSPEED_GAIN if self._guarded else None)), law=law,
            det_tol=SOLVE_TOL)
        finished = stopping and abs(remaining) < 0.01 and abs(v) < 0.01
        return self._finish(u0, u1, v, w, self.segment, h, h_dot, v_ref - v, det, finished)

    def _track(self, kin: ReferencePoint, v: float, w: float, v_d: float, dt: float
               ) -> ControlOutput:
        """Type I: ``P_l`` tracks the point at arc length ``s_ref`` (``s_ref' = v_d``)."""
        path = self.path
        assert path is not None
        x_l, y_l, vx, vy, ju, a0 = kin
        self._s_ref = min(path.length, max(0.0, self._s_ref + v_d * dt))
        s = self._s_ref
        xd, yd = path.point_at(s)
        moving = 0.0 < s < path.length
        tx, ty = path.tangent_at(s)
        index, proj = path.locate(xd, yd, self.segment)
        self.segment = index
        u0, u1, det, err = track_accelerations(self._loop, FLOAT_OPS, ju, a0, x_l, y_l, vx, vy,
                                               v, v_d, dt, (xd, yd, tx, ty), proj.curvature,
                                               moving, SOLVE_TOL)
        self.regime = _TRACKING
        finished = s >= path.length and err < 0.01 and abs(v) < 0.01
        speed_err = (v_d if moving else 0.0) - v
        return self._finish(u0, u1, v, w, index, err, 0.0, speed_err, det, finished, xd, yd)
