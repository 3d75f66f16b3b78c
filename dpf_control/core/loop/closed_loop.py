"""Closed loop in pure Python: the core controller driving the core simulator (no ROS).

Used by tests, sweeps and benchmarks; it reproduces what the two nodes do in lockstep: at each
control period the controller sees the (optionally noisy) base_link pose and twist and returns
torques that the plant holds over the period.

Without ``engine`` the plant is :class:`~dpf_sim.integrate.Plant` and the controller sees the
odometry alone (the law without its protections). With ``engine='native'`` or ``'mujoco'``
(:func:`dpf_sim.engines.make_engine`) the loop steps that engine, as the simulator node does,
and the controller gets the joint states too (the wheels' own rates and applied torques,
:class:`~dpf_control.core.law.traction.Wheels`), as the controller node does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.regime import Regime
from dpf_control.core.law.traction import Wheels
from dpf_control.core.modes import make_controller
from dpf_control.core.paths.path import GeometricPath
from dpf_sim.engine import Engine
from dpf_sim.engines import make_engine
from dpf_sim.integrate import Plant
from dpf_sim.model import (
    SLIP_STATE_SIZE,
    STATE_SIZE,
    base_pose,
    chassis_twist,
    forward_speed,
    slip_state,
    state_from_pose,
    yaw_rate,
)
from dpf_sim.noise import Measurement, MeasurementNoise, NoiseOptions
from dpf_sim.params import CommandDelay, PlantOptions, RobotParams

SpeedProfile = float | Callable[[float], float]


@dataclass
class Trace:
    """Time histories of one simulated run, one row per control step (arrays of equal length).

    Produced by :func:`run` and, for the robots it is asked to record, by
    :func:`dpf_control.core.loop.batch.run_batch` (``BatchResult.histories``); read by the tests,
    :mod:`dpf_control.analysis.plant_study`, :mod:`dpf_control.analysis.compare` and the bench. It
    holds what only a simulation knows: the true plant states (``states``, the pose and speeds
    without measurement noise) and the controller's internals at each step (``h1``, ``regime``,
    ``det_phi``, the reference ``x_ref``, ``y_ref``). A recorded run is a
    :class:`dpf_control.analysis.runlog.RunLog` instead (measured odometry, the messages'
    provenance); both become a :class:`dpf_control.analysis.metrics.RunSeries` (the common input of
    the metrics) through :func:`dpf_control.analysis.metrics.run_series`.
    """

    t: np.ndarray
    x: np.ndarray          # base_link x (true)
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray          # forward speed of P_o (true)
    w: np.ndarray          # yaw rate
    tau: np.ndarray        # (n, 2) commanded torques [right, left]
    h1: np.ndarray         # controller's h_1
    h1_dot: np.ndarray
    segment: np.ndarray
    regime: list[Regime]
    det_phi: np.ndarray
    finished: np.ndarray
    states: np.ndarray     # (n, 7) true plant states; (n, 10) with slip (zero slips: rolling)
    x_ref: np.ndarray
    y_ref: np.ndarray
    effort: np.ndarray | None = None
    """``(n, 2)`` torques the plant applied over the period before each step (engine runs)."""
    protection: list | None = None
    """Each step's :class:`~dpf_control.core.law.controller.Protection` (engine runs of the
    dynamic laws)."""

    def slip_speed(self) -> np.ndarray:
        """Largest slip speed of the wheels' contacts at each step (m/s): ``max(|sigma_r|,
        |sigma_l|, |v_lat|)`` of a ten-entry state, zero for a rolling one."""
        if self.states.shape[1] < 10:
            return np.zeros(len(self.t))
        return np.abs(self.states[:, 7:10]).max(axis=1)


def run(
    path: GeometricPath,
    config: ControllerConfig | None = None,
    *,
    plant_params: RobotParams | None = None,
    plant_options: PlantOptions | None = None,
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    initial_speed: float = 0.0,
    desired_speed: SpeedProfile = 1.0,
    duration: float = 10.0,
    period: float = 0.01,
    substeps: int = 1,
    noise: NoiseOptions | None = None,
    plant_changes: Sequence[tuple[float, PlantOptions]] = (),
    engine: str | None = None,
    engine_options: dict | None = None,
    resets: Sequence[tuple[float, tuple[float, float, float]]] = (),
) -> Trace:
    """Simulate ``duration`` seconds of the closed loop; returns the :class:`Trace`.

    The plant applies each command ``plant_options.command_delay`` periods late;
    ``plant_changes``: ``(t, options)`` pairs, the plant's options from the first step at or
    after ``t`` on (a payload put on while moving); their delays are ignored. With slip
    (``PlantOptions.slip``), the controller measures the chassis (its twist, as the odometry
    of a simulator) and the wheels' own rates and angles (as its joint states).

    ``engine``: step that engine (:func:`dpf_sim.engines.make_engine`, ``engine_options`` its
    keyword options) and give the controller the joint states as well (:func:`run_engine`;
    ``resets``: its ``(t, pose)`` pairs, where the robot is put at rest, as ``/initialpose``).
    """
    if engine is not None:
        return run_engine(path, config, engine, plant_params=plant_params,
                          plant_options=plant_options, initial_pose=initial_pose,
                          initial_speed=initial_speed, desired_speed=desired_speed,
                          duration=duration, period=period, substeps=substeps, noise=noise,
                          plant_changes=plant_changes, engine_options=engine_options,
                          resets=resets)
    if resets:
        raise ValueError('resets need an engine (engine=native or mujoco)')
    config = config or ControllerConfig()
    params = plant_params or config.model
    plant = Plant(params, plant_options)
    delay = CommandDelay(plant.options.command_delay)
    changes = sorted(plant_changes, key=lambda item: item[0])
    ctl = make_controller(config)
    meas_noise = MeasurementNoise(noise or NoiseOptions())
    x = state_from_pose(*initial_pose, params, speed=initial_speed)
    slips = plant.options.slip or any(o.slip for _, o in changes)
    if plant.options.slip:
        x = slip_state(x)
    ctl.set_path(path, *initial_pose)
    speed = desired_speed if callable(desired_speed) else (lambda _t, s=desired_speed: s)
    n = round(duration / period) + 1
    rows = []
    states = np.zeros((n, SLIP_STATE_SIZE if slips else STATE_SIZE))
    for k in range(n):
        t = k * period
        while changes and changes[0][0] <= t + 1e-9:
            plant.set_options(changes.pop(0)[1])
            x = slip_state(x) if plant.options.slip else x[:STATE_SIZE]
        xo, yo, yaw = base_pose(x, params)
        if slips:   # the chassis (odometry), which differs from the wheels while they slide
            v, _, w = chassis_twist(x, params)
        else:
            v, w = forward_speed(x[5], x[6], params), yaw_rate(x[5], x[6], params)
        m = meas_noise.apply(Measurement(xo, yo, yaw, v, w, (x[3], x[4]), (x[5], x[6])))
        out = ctl.step(t, m.x, m.y, m.yaw, m.linear, m.angular, speed(t))
        rows.append((t, xo, yo, yaw, v, w, out.tau_r, out.tau_l, out.h1, out.h1_dot,
                     out.segment, out.det_phi, out.finished, out.x_ref, out.y_ref, out.regime))
        states[k, :len(x)] = x
        x = plant.step(x, delay.push((out.tau_r, out.tau_l)), period, substeps)
    cols = list(zip(*rows, strict=True))
    arr = [np.asarray(c, dtype=float) for c in cols[:15]]
    return Trace(t=arr[0], x=arr[1], y=arr[2], yaw=arr[3], v=arr[4], w=arr[5],
                 tau=np.column_stack([arr[6], arr[7]]), h1=arr[8], h1_dot=arr[9],
                 segment=arr[10].astype(int), det_phi=arr[11], finished=arr[12].astype(bool),
                 x_ref=arr[13], y_ref=arr[14], regime=list(cols[15]), states=states)


def observed_state(engine: Engine, params: RobotParams) -> tuple[float, ...]:
    """The ten-entry state of :data:`dpf_sim.model.SLIP_STATE_NAMES` of what ``engine``
    shows (:class:`~dpf_sim.engine.Observation`): ``P_c`` from base_link, the wheels' angles
    and rates, the contacts' slip speeds ``sigma_r,l = v +- b w - r nu_r,l`` and ``v_lat``
    (for the native engine with slip: its state)."""
    o = engine.observe()
    p = params
    (nu_r, nu_l), (th_r, th_l) = o.wheel_velocity, o.wheel_position
    return (o.x + p.d * math.cos(o.yaw), o.y + p.d * math.sin(o.yaw), o.yaw, th_r, th_l,
            nu_r, nu_l, o.v + p.b * o.w - p.r * nu_r, o.v - p.b * o.w - p.r * nu_l, o.v_lat)


def run_engine(
    path: GeometricPath,
    config: ControllerConfig | None,
    engine: str,
    *,
    plant_params: RobotParams | None = None,
    plant_options: PlantOptions | None = None,
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    initial_speed: float = 0.0,
    desired_speed: SpeedProfile = 1.0,
    duration: float = 10.0,
    period: float = 0.01,
    substeps: int = 1,
    noise: NoiseOptions | None = None,
    plant_changes: Sequence[tuple[float, PlantOptions]] = (),
    engine_options: dict | None = None,
    resets: Sequence[tuple[float, tuple[float, float, float]]] = (),
) -> Trace:
    """:func:`run` on the engine ``engine`` (``native``, ``mujoco``): the loop of the two
    nodes in lockstep. Each step the controller gets the odometry (pose, the chassis twist)
    and the joint states (:class:`~dpf_control.core.law.traction.Wheels`: the wheels' own
    rates, the torques applied over the period before, the lateral speed), with the noise of
    ``noise`` on what the simulator node adds it to; the engine holds the torques over the
    period (its command delay and motor limit). ``states`` are ten entries of what the engine
    shows (:func:`observed_state`: the slip speeds, zero while the wheels roll). ``resets``:
    ``(t, (x, y, yaw))`` pairs, the robot put at rest at that base_link pose at the first
    step at or after ``t`` (as the simulator node does on ``/initialpose``)."""
    config = config or ControllerConfig()
    params = plant_params or config.model
    options = plant_options or PlantOptions()
    sim = make_engine(engine, params, options, substeps, **(engine_options or {}))
    sim.reset(*initial_pose, speed=initial_speed)
    changes = sorted(plant_changes, key=lambda item: item[0])
    moves = sorted(resets, key=lambda item: item[0])
    ctl = make_controller(config)
    noise = noise or NoiseOptions()
    meas_noise = MeasurementNoise(noise)
    slip_noise = math.hypot(noise.linear, params.b * noise.angular)   # the twist's covariance
    ctl.set_path(path, *initial_pose)
    speed = desired_speed if callable(desired_speed) else (lambda _t, s=desired_speed: s)
    n = round(duration / period) + 1
    rows = []
    states = np.zeros((n, SLIP_STATE_SIZE))
    effort = np.zeros((n, 2))
    guard = []
    protection = getattr(ctl, 'protection', None)
    for k in range(n):
        t = k * period
        while changes and changes[0][0] <= t + 1e-9:
            sim.set_options(changes.pop(0)[1])
        while moves and moves[0][0] <= t + 1e-9:
            sim.reset(*moves.pop(0)[1])
        o = sim.observe()
        m = meas_noise.apply(Measurement(o.x, o.y, o.yaw, o.v, o.w, o.wheel_position,
                                         o.wheel_velocity))
        wheels = Wheels(m.wheel_velocity[0], m.wheel_velocity[1], o.effort[0], o.effort[1],
                        o.v_lat, slip_noise)
        out = ctl.step(t, m.x, m.y, m.yaw, m.linear, m.angular, speed(t), wheels=wheels)
        rows.append((t, o.x, o.y, o.yaw, o.v, o.w, out.tau_r, out.tau_l, out.h1, out.h1_dot,
                     out.segment, out.det_phi, out.finished, out.x_ref, out.y_ref, out.regime))
        states[k] = observed_state(sim, params)
        effort[k] = o.effort
        if protection is not None:
            guard.append(protection())
        sim.step(out.tau_r, out.tau_l, period)
    cols = list(zip(*rows, strict=True))
    arr = [np.asarray(c, dtype=float) for c in cols[:15]]
    return Trace(t=arr[0], x=arr[1], y=arr[2], yaw=arr[3], v=arr[4], w=arr[5],
                 tau=np.column_stack([arr[6], arr[7]]), h1=arr[8], h1_dot=arr[9],
                 segment=arr[10].astype(int), det_phi=arr[11], finished=arr[12].astype(bool),
                 x_ref=arr[13], y_ref=arr[14], regime=list(cols[15]), states=states,
                 effort=effort, protection=guard or None)
