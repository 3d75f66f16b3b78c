"""Closed loop in pure Python: the core controller driving the core simulator (no ROS).

Used by tests, sweeps and benchmarks; it reproduces what the two nodes do in lockstep: at each
control period the controller sees the (optionally noisy) base_link pose and twist and returns
torques that the plant holds over the period.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.regime import Regime
from dpf_control.core.modes import make_controller
from dpf_control.core.paths.path import GeometricPath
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
) -> Trace:
    """Simulate ``duration`` seconds of the closed loop; returns the :class:`Trace`.

    The plant applies each command ``plant_options.command_delay`` periods late;
    ``plant_changes``: ``(t, options)`` pairs, the plant's options from the first step at or
    after ``t`` on (a payload put on while moving); their delays are ignored. With slip
    (``PlantOptions.slip``), the controller measures the chassis (its twist, as the odometry
    of a simulator) and the wheels' own rates and angles (as its joint states).
    """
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
