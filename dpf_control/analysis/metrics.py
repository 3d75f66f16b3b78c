"""Performance metrics of one path-following run, from plain arrays (pure: numpy only).

Inputs are time histories of the base_link point ``P_o`` as a simulator or an odometry source
reports them: time ``t`` (s, strictly increasing), position ``(x, y)`` (m), yaw ``phi`` (rad),
forward speed ``v`` of ``P_o`` (m/s), yaw rate ``w`` (rad/s), wheel torques ``tau`` (``(n, 2)``,
``[right, left]``, N m), the desired speed ``v_d`` (m/s, an array or a scalar; ``nan`` where
unknown) and the desired :class:`~dpf_control.core.paths.path.GeometricPath`.

Geometry (paper section 2.3, ``dpf_sim.model``): the reference point is
``P_l = P_o + (d + L) X`` with ``X = (cos phi, sin phi)``; ``b`` is half the track and ``r``
the wheel radius (defaults: :class:`dpf_sim.params.RobotParams`, ``L = 0``).

Per sample ``k`` (:func:`run_series`):

* ``h_k``: the **signed cross-track error** of ``P_l``, positive to the left of travel: the
  signed distance to the carrier of the current segment (:mod:`~dpf_control.core.paths.geometry`).
  The segment is the one nearest to ``P_l`` at the first sample (:meth:`GeometricPath.closest`),
  then advanced by segment switching (:meth:`GeometricPath.locate`), as the controller does.
* ``s_k``: global arc length of the foot of ``P_l`` (not clamped).
* ``cos psi_k = t . X``: cosine of the angle between the heading and the path tangent ``t`` at
  the foot. The Type IV law is singular at ``cos psi = 0`` (``det Phi = r c (d + L) cos psi``).
* wheel rates ``nu_r = (v + b w) / r``, ``nu_l = (v - b w) / r`` unless measured ones are given;
  the mechanical power ``p_k = tau_r nu_r + tau_l nu_l``.

Times in :class:`RunMetrics` are measured from the first sample, ``t - t_0``. ``RMS`` of a
sampled signal ``f`` is time-weighted with the trapezoidal rule,
``sqrt(int f^2 dt / (t_end - t_start))`` (``|f|`` for a single sample). Torques are commands
held over the control period (zero-order hold): sample ``k`` acts over ``[t_k, t_{k+1})``.

Worked example (checked by ``test_metrics``): ``P_l`` moving along the line ``y = 0`` with
``h(t) = 0.5 exp(-t / 2)`` enters and stays within 5 cm at ``t = 2 ln 10 = 4.605 s`` and within
1 cm at ``t = 2 ln 50 = 7.824 s``, with no sign change of ``h``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.paths.tables import PathTables
from dpf_sim.params import RobotParams

__all__ = [
    'RunMetrics',
    'RunSeries',
    'Tolerances',
    'compute_metrics',
    'format_table',
    'run_series',
    'run_series_batch',
    'summarize',
]

_DEFAULT_ROBOT = RobotParams()


@dataclass(frozen=True)
class Tolerances:
    """Thresholds of the metrics (SI units, angles in radians)."""

    near: float = 0.05
    """Cross-track band (m) of ``time_to_5cm``, ``first_within_5cm`` and the converged window."""
    fine: float = 0.01
    """Cross-track band (m) of ``time_to_1cm``."""
    end_distance: float = 0.05
    """``end_reached``: largest distance (m) of ``P_l`` to the path's end at the last sample."""
    end_speed: float = 0.05
    """``end_reached``: largest ``|v|`` (m/s) at the last sample."""
    singular_angle: float = math.radians(80.0)
    """Near the singular set when ``|cos psi| < cos(singular_angle)``."""
    sign_deadband: float = 1e-3
    """Samples with ``|h| <= sign_deadband`` (m) are ignored when counting sign changes."""


@dataclass(frozen=True, eq=False)
class RunSeries:
    """Per-sample histories of one run (arrays of length ``n``; see the module docstring).

    The one input of :func:`summarize`, the plots and the comparison, whatever the run's source:
    :func:`run_series` builds it from a simulated :class:`dpf_control.core.loop.closed_loop.Trace`
    or a recorded :class:`dpf_control.analysis.runlog.RunLog` (the pose, speeds and torques they
    both have), and adds what the metrics need and neither source holds: the reference point
    ``P_l``, the signed cross-track error ``h`` and the arc length ``s`` on the given path (segment
    switching as the controller does), the heading to the path and the wheel rates.
    """

    t: np.ndarray
    x: np.ndarray
    """base_link ``P_o`` x (m)."""
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    """Forward speed of ``P_o`` (m/s)."""
    w: np.ndarray
    tau: np.ndarray
    """``(n, 2)`` torques ``[right, left]`` (N m)."""
    v_d: np.ndarray
    """Desired speed (m/s), ``nan`` where unknown."""
    wheel_rates: np.ndarray
    """``(n, 2)`` wheel rates ``[nu_r, nu_l]`` (rad/s), measured or from ``v``, ``w``."""
    x_l: np.ndarray
    """Reference point ``P_l`` x (m)."""
    y_l: np.ndarray
    h: np.ndarray
    """Signed cross-track error of ``P_l`` (m), left positive."""
    s: np.ndarray
    """Global arc length of the foot of ``P_l`` (m), not clamped."""
    segment: np.ndarray
    """Segment index used for ``h`` (int)."""
    cos_psi: np.ndarray
    """Cosine of the heading relative to the path tangent at the foot."""
    path: GeometricPath
    b: float
    r: float
    d: float
    L: float

    def __len__(self) -> int:
        return len(self.t)

    @property
    def power(self) -> np.ndarray:
        """Mechanical power per wheel ``tau_i nu_i`` (W), ``(n, 2)``."""
        return self.tau * self.wheel_rates


@dataclass(frozen=True)
class RunMetrics:
    """Summary of one run. Lengths m, times s (from the first sample), speeds m/s, torques N m,
    energies J; ``nan`` where a metric is undefined (e.g. never within 5 cm)."""

    samples: int
    """Number of samples ``n``."""
    duration: float
    """``t_end - t_0``."""
    path_length: float
    """Length of the desired path."""
    cte_rms: float
    """``RMS(h)`` over the run."""
    cte_max: float
    """``max |h|``."""
    cte_final: float
    """``|h|`` at the last sample."""
    cte_rms_converged: float
    """``RMS(h)`` from ``first_within_5cm`` on (``nan`` if never within)."""
    cte_max_converged: float
    """``max |h|`` from ``first_within_5cm`` on (``nan`` if never within)."""
    first_within_5cm: float
    """First time with ``|h| <= near`` (linear interpolation between samples)."""
    time_to_5cm: float
    """Settling time: the time after which ``|h| <= near`` holds until the end (the last
    crossing into the band, interpolated linearly; ``0`` if it holds from the start, ``nan`` if
    the last sample is outside)."""
    time_to_1cm: float
    """As ``time_to_5cm`` for the band ``fine`` (1 cm)."""
    progress: float
    """Arc length of the foot of ``P_l`` at the last sample, clamped to ``[0, path_length]``
    (on a full circle it wraps each lap)."""
    progress_fraction: float
    """``progress / path_length``."""
    speed_error_rms: float
    """``RMS(v_d - v)`` over the samples where ``v_d`` is known (a controller that stops at the
    end of the path while ``v_d`` stays counts the stop as speed error)."""
    speed_error_final: float
    """``v_d - v`` at the last sample."""
    sign_changes: int
    """Sign changes of ``h``, counted over the samples with ``|h| > sign_deadband``."""
    overshoot: float
    """Largest excursion of ``h`` to the side opposite to its initial sign:
    ``max(0, max_k(-sgn(h_first) h_k))``, ``h_first`` the first ``h`` outside the deadband."""
    torque_peak: float
    """``max_k max_i |tau_i,k|``."""
    torque_rms: float
    """``sqrt(sum_k (tau_r,k^2 + tau_l,k^2) / 2 dt_k / (t_end - t_0))`` (torques held over
    ``dt_k = t_{k+1} - t_k``)."""
    energy: float
    """Mechanical work of the motors ``E = sum_k sum_i tau_i,k (nu_i,k + nu_i,k+1) / 2 dt_k``:
    the integral of ``sum_i tau_i nu_i dt`` with the torques held and the wheel rates linear
    over each period."""
    energy_positive: float
    """Work of the motors while driving only, each wheel on its own:
    ``sum_k sum_i max(0, tau_i,k (nu_i,k + nu_i,k+1) / 2) dt_k``."""
    singular_samples: int
    """Samples with ``|cos psi| < cos(singular_angle)`` (80 deg)."""
    singular_fraction: float
    """``singular_samples / samples``."""
    det_phi_singular_samples: int | None
    """Recorded controller states with ``|det Phi| < r c |d + L| cos(singular_angle)``,
    ``c = r / (2 b)``; ``None`` when no ``det Phi`` was recorded."""
    end_distance: float
    """Distance of ``P_l`` to the path's end point at the last sample."""
    final_speed: float
    """``v`` at the last sample."""
    end_reached: bool
    """``end_distance <= end_distance tolerance`` and ``|final_speed| < end_speed``."""

    def to_dict(self) -> dict[str, float | int | bool | None]:
        """Plain Python values keyed by field name (``nan`` kept; JSON writers map it)."""
        return dict(asdict(self))


# --- series ----------------------------------------------------------------------------------

def _column(values: np.ndarray | Sequence[float] | float, n: int, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f'{name} must have shape ({n},), got {arr.shape}')
    return arr


def _pair(values: np.ndarray | Sequence[Sequence[float]], n: int, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n, 2):
        raise ValueError(f'{name} must have shape ({n}, 2), got {arr.shape}')
    return arr


def run_series(
    t: np.ndarray | Sequence[float],
    x: np.ndarray | Sequence[float],
    y: np.ndarray | Sequence[float],
    yaw: np.ndarray | Sequence[float],
    v: np.ndarray | Sequence[float],
    w: np.ndarray | Sequence[float],
    tau: np.ndarray | Sequence[Sequence[float]],
    desired_speed: np.ndarray | Sequence[float] | float,
    path: GeometricPath,
    *,
    wheel_rates: np.ndarray | Sequence[Sequence[float]] | None = None,
    b: float = _DEFAULT_ROBOT.b,
    r: float = _DEFAULT_ROBOT.r,
    d: float = _DEFAULT_ROBOT.d,
    L: float = 0.0,
) -> RunSeries:
    """The per-sample histories of a run (``P_l``, ``h``, ``s``, ``cos psi``, wheel rates).

    Raises:
        ValueError: Arrays of different lengths, no sample, non-increasing ``t``, or
            ``b``/``r`` not positive.
    """
    t_arr = np.asarray(t, dtype=float)
    if t_arr.ndim != 1 or len(t_arr) == 0:
        raise ValueError(f't must be a non-empty 1-D array, got shape {t_arr.shape}')
    n = len(t_arr)
    if n > 1 and not np.all(np.diff(t_arr) > 0.0):
        raise ValueError('t must be strictly increasing')
    if not (b > 0.0 and r > 0.0):
        raise ValueError(f'b and r must be positive, got b={b}, r={r}')
    cols = {name: _column(val, n, name) for name, val in
            (('x', x), ('y', y), ('yaw', yaw), ('v', v), ('w', w))}
    v_d = _column(desired_speed, n, 'desired_speed')
    torque = _pair(tau, n, 'tau')
    if wheel_rates is None:
        rates = np.column_stack([(cols['v'] + b * cols['w']) / r,
                                 (cols['v'] - b * cols['w']) / r])
    else:
        rates = _pair(wheel_rates, n, 'wheel_rates')
    lead = d + L
    cos_phi, sin_phi = np.cos(cols['yaw']), np.sin(cols['yaw'])
    x_l = cols['x'] + lead * cos_phi
    y_l = cols['y'] + lead * sin_phi
    h = np.empty(n)
    s = np.empty(n)
    seg = np.empty(n, dtype=int)
    cos_psi = np.empty(n)
    index = -1
    for k in range(n):
        xk, yk = float(x_l[k]), float(y_l[k])
        if index < 0:
            index, proj = path.acquire(xk, yk)
        else:
            index, proj = path.locate(xk, yk, index)
        h[k] = proj.distance
        s[k] = path.global_s(index, proj)
        seg[k] = index
        cos_psi[k] = proj.tangent[0] * cos_phi[k] + proj.tangent[1] * sin_phi[k]
    return RunSeries(t=t_arr, x=cols['x'], y=cols['y'], yaw=cols['yaw'], v=cols['v'],
                     w=cols['w'], tau=torque, v_d=v_d, wheel_rates=rates, x_l=x_l, y_l=y_l,
                     h=h, s=s, segment=seg, cos_psi=cos_psi, path=path, b=float(b),
                     r=float(r), d=float(d), L=float(L))


def run_series_batch(
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    yaw: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    tau_r: np.ndarray,
    tau_l: np.ndarray,
    desired_speed: np.ndarray,
    paths: Sequence[GeometricPath],
    samples: Sequence[int],
    *,
    b: Sequence[float],
    r: Sequence[float],
    d: Sequence[float],
    L: Sequence[float],
) -> list[RunSeries]:
    """:func:`run_series` of ``N`` runs at once (the batch core's histories).

    ``t``: ``(steps,)`` sample times common to the runs; ``x`` ... ``desired_speed``:
    ``(steps, N)``, run ``i`` in column ``i``, of which its first ``samples[i]`` rows count;
    ``paths``, ``samples``, ``b``, ``r``, ``d``, ``L``: one per run. The segment switching of
    all runs goes step by step in numpy (:class:`~dpf_control.core.paths.tables.PathTables`),
    with the formulas of :func:`run_series` (the same numbers up to an ulp of numpy's
    ``hypot`` and ``arctan2``). Inputs are not checked (they come from a simulation).
    """
    steps, n = x.shape
    lead = np.asarray(d, dtype=float) + np.asarray(L, dtype=float)
    cos_phi, sin_phi = np.cos(yaw), np.sin(yaw)
    x_l = x + lead * cos_phi
    y_l = y + lead * sin_phi
    tables = PathTables(list(paths), n)
    h = np.empty((steps, n))
    s = np.empty((steps, n))
    seg = np.empty((steps, n), dtype=int)
    cos_psi = np.empty((steps, n))
    row = tables.acquire([float(a) for a in x_l[0]], [float(a) for a in y_l[0]])
    with np.errstate(all='ignore'):    # a point at an arc's centre: its middle, as the scalar
        proj = tables.project(x_l[0], y_l[0], None if tables.single else row)
        for k in range(steps):
            if k:
                row, proj = tables.locate(x_l[k], y_l[k], row)
            h[k] = proj.distance
            s[k] = tables.offsets.take(row) + proj.s
            seg[k] = row - tables.base
            cos_psi[k] = proj.tx * cos_phi[k] + proj.ty * sin_phi[k]
    out = []
    for i in range(n):
        m = int(samples[i])
        bi, ri = float(b[i]), float(r[i])
        vi, wi = v[:m, i], w[:m, i]
        out.append(RunSeries(
            t=t[:m], x=x[:m, i], y=y[:m, i], yaw=yaw[:m, i], v=vi, w=wi,
            tau=np.column_stack([tau_r[:m, i], tau_l[:m, i]]), v_d=desired_speed[:m, i],
            wheel_rates=np.column_stack([(vi + bi * wi) / ri, (vi - bi * wi) / ri]),
            x_l=x_l[:m, i], y_l=y_l[:m, i], h=h[:m, i], s=s[:m, i], segment=seg[:m, i],
            cos_psi=cos_psi[:m, i], path=paths[i], b=bi, r=ri, d=float(d[i]),
            L=float(L[i])))
    return out


# --- scalar metrics --------------------------------------------------------------------------

def _rms(f: np.ndarray, t: np.ndarray) -> float:
    """Time-weighted RMS (trapezoidal); ``|f|`` for one sample, ``nan`` for none."""
    if len(f) == 0:
        return math.nan
    if len(f) == 1:
        return float(abs(f[0]))
    span = float(t[-1] - t[0])
    return math.sqrt(float(np.trapezoid(f * f, t)) / span)


def _crossing(a: np.ndarray, t: np.ndarray, k: int, tol: float) -> float:
    """Time where ``a`` falls to ``tol`` between samples ``k - 1`` (outside) and ``k``."""
    a0, a1 = float(a[k - 1]), float(a[k])
    frac = (a0 - tol) / (a0 - a1) if a0 != a1 else 1.0
    return float(t[k - 1] + min(max(frac, 0.0), 1.0) * (t[k] - t[k - 1]))


def _settling_time(a: np.ndarray, t: np.ndarray, tol: float) -> float:
    """Time after which ``a <= tol`` holds to the end (``nan`` if the last sample is outside)."""
    outside = np.flatnonzero(a > tol)
    if outside.size == 0:
        return float(t[0])
    k = int(outside[-1]) + 1
    if k >= len(a):
        return math.nan
    return _crossing(a, t, k, tol)


def _first_entry(a: np.ndarray, t: np.ndarray, tol: float) -> tuple[float, int]:
    """First time with ``a <= tol`` and the first sample index inside (``nan, -1`` if never)."""
    inside = np.flatnonzero(a <= tol)
    if inside.size == 0:
        return math.nan, -1
    k = int(inside[0])
    return (float(t[0]) if k == 0 else _crossing(a, t, k, tol)), k


def _sign_changes(h: np.ndarray, deadband: float) -> tuple[int, float]:
    """Sign changes of ``h`` outside the deadband, and the overshoot (see RunMetrics)."""
    signs = np.sign(h[np.abs(h) > deadband])
    if signs.size == 0:
        return 0, 0.0
    changes = int(np.count_nonzero(signs[1:] != signs[:-1]))
    overshoot = max(0.0, float(np.max(-signs[0] * h)))
    return changes, overshoot


def _hold_work(series: RunSeries) -> tuple[float, float, float]:
    """Energy, positive energy, and the held-torque mean square (J, J, N^2 m^2 s)."""
    t, tau, nu = series.t, series.tau, series.wheel_rates
    if len(t) < 2:
        return 0.0, 0.0, 0.0
    dt = np.diff(t)
    held = tau[:-1]
    work = held * 0.5 * (nu[:-1] + nu[1:]) * dt[:, None]
    square = float(np.sum(0.5 * np.sum(held * held, axis=1) * dt))
    return float(np.sum(work)), float(np.sum(np.maximum(work, 0.0))), square


def summarize(series: RunSeries, *, det_phi: np.ndarray | Sequence[float] | None = None,
              tolerances: Tolerances | None = None) -> RunMetrics:
    """The :class:`RunMetrics` of a :class:`RunSeries` (formulas in the field docstrings).

    ``det_phi``: recorded ``det Phi`` of the controller (any sampling; non-finite values are
    ignored), for ``det_phi_singular_samples``.
    """
    tol = tolerances or Tolerances()
    t, h = series.t, series.h
    a = np.abs(h)
    n = len(t)
    duration = float(t[-1] - t[0])
    t0 = float(t[0])

    first, k_in = _first_entry(a, t, tol.near)
    if k_in >= 0:
        rms_conv = _rms(h[k_in:], t[k_in:])
        max_conv = float(np.max(a[k_in:]))
    else:
        rms_conv = max_conv = math.nan

    length = series.path.length
    progress = min(max(float(series.s[-1]), 0.0), length)

    err = series.v_d - series.v
    known = np.isfinite(err)
    speed_rms = _rms(err[known], t[known])

    changes, overshoot = _sign_changes(h, tol.sign_deadband)
    energy, energy_pos, square = _hold_work(series)
    torque_rms = math.sqrt(square / duration) if n > 1 else float(
        math.sqrt(0.5 * float(np.sum(series.tau[0] ** 2))))

    singular = int(np.count_nonzero(np.abs(series.cos_psi) < math.cos(tol.singular_angle)))
    det_count: int | None = None
    if det_phi is not None:
        det = np.asarray(det_phi, dtype=float)
        det = det[np.isfinite(det)]
        c = series.r / (2.0 * series.b)
        limit = series.r * c * abs(series.d + series.L) * math.cos(tol.singular_angle)
        det_count = int(np.count_nonzero(np.abs(det) < limit))

    ex, ey = series.path.end
    end_distance = math.hypot(float(series.x_l[-1]) - ex, float(series.y_l[-1]) - ey)
    final_speed = float(series.v[-1])
    return RunMetrics(
        samples=n,
        duration=duration,
        path_length=length,
        cte_rms=_rms(h, t),
        cte_max=float(np.max(a)),
        cte_final=float(a[-1]),
        cte_rms_converged=rms_conv,
        cte_max_converged=max_conv,
        first_within_5cm=first - t0,
        time_to_5cm=_settling_time(a, t, tol.near) - t0,
        time_to_1cm=_settling_time(a, t, tol.fine) - t0,
        progress=progress,
        progress_fraction=progress / length,
        speed_error_rms=speed_rms,
        speed_error_final=float(err[-1]),
        sign_changes=changes,
        overshoot=overshoot,
        torque_peak=float(np.max(np.abs(series.tau))),
        torque_rms=torque_rms,
        energy=energy,
        energy_positive=energy_pos,
        singular_samples=singular,
        singular_fraction=singular / n,
        det_phi_singular_samples=det_count,
        end_distance=end_distance,
        final_speed=final_speed,
        end_reached=bool(end_distance <= tol.end_distance and abs(final_speed) < tol.end_speed),
    )


def compute_metrics(
    t: np.ndarray | Sequence[float],
    x: np.ndarray | Sequence[float],
    y: np.ndarray | Sequence[float],
    yaw: np.ndarray | Sequence[float],
    v: np.ndarray | Sequence[float],
    w: np.ndarray | Sequence[float],
    tau: np.ndarray | Sequence[Sequence[float]],
    desired_speed: np.ndarray | Sequence[float] | float,
    path: GeometricPath,
    *,
    wheel_rates: np.ndarray | Sequence[Sequence[float]] | None = None,
    det_phi: np.ndarray | Sequence[float] | None = None,
    b: float = _DEFAULT_ROBOT.b,
    r: float = _DEFAULT_ROBOT.r,
    d: float = _DEFAULT_ROBOT.d,
    L: float = 0.0,
    tolerances: Tolerances | None = None,
) -> RunMetrics:
    """:func:`summarize` of :func:`run_series`: the metrics of one run from its arrays."""
    series = run_series(t, x, y, yaw, v, w, tau, desired_speed, path, wheel_rates=wheel_rates,
                        b=b, r=r, d=d, L=L)
    return summarize(series, det_phi=det_phi, tolerances=tolerances)


# --- tables ----------------------------------------------------------------------------------

_ROWS: tuple[tuple[str, str, str], ...] = (
    # field, label, format
    ('samples', 'samples', 'd'),
    ('duration', 'duration [s]', '.2f'),
    ('path_length', 'path length [m]', '.3f'),
    ('cte_rms', 'cross-track RMS [m]', '.4f'),
    ('cte_max', 'cross-track max [m]', '.4f'),
    ('cte_final', 'cross-track final [m]', '.4f'),
    ('cte_rms_converged', 'cross-track RMS after 5 cm [m]', '.4f'),
    ('cte_max_converged', 'cross-track max after 5 cm [m]', '.4f'),
    ('first_within_5cm', 'first within 5 cm [s]', '.3f'),
    ('time_to_5cm', 'settled within 5 cm [s]', '.3f'),
    ('time_to_1cm', 'settled within 1 cm [s]', '.3f'),
    ('progress', 'progress [m]', '.3f'),
    ('progress_fraction', 'progress [fraction]', '.3f'),
    ('speed_error_rms', 'speed error RMS [m/s]', '.4f'),
    ('speed_error_final', 'speed error final [m/s]', '.4f'),
    ('sign_changes', 'sign changes of h1', 'd'),
    ('overshoot', 'overshoot [m]', '.4f'),
    ('torque_peak', 'torque peak [N m]', '.3f'),
    ('torque_rms', 'torque RMS [N m]', '.3f'),
    ('energy', 'energy [J]', '.2f'),
    ('energy_positive', 'positive work [J]', '.2f'),
    ('singular_samples', 'near singular (|cos psi|<cos 80)', 'd'),
    ('det_phi_singular_samples', 'near singular (det Phi)', 'd'),
    ('end_distance', 'P_l to path end [m]', '.3f'),
    ('final_speed', 'final speed [m/s]', '.3f'),
    ('end_reached', 'end reached', ''),
)


def _cell(value: object, fmt: str) -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float) and math.isnan(value):
        return 'nan'
    return format(value, fmt)


def format_table(runs: Sequence[tuple[str, RunMetrics]], *, markdown: bool = False) -> str:
    """A table with one row per metric and one column per run (named by ``runs[i][0]``).

    Plain text (aligned columns) by default, a GitHub markdown table with ``markdown=True``.
    """
    header = ['metric', *(name for name, _ in runs)]
    body = [[label, *(_cell(getattr(m, name), fmt) for _, m in runs)]
            for name, label, fmt in _ROWS]
    if markdown:
        esc = [[c.replace('|', '\\|') for c in row] for row in [header, *body]]
        lines = ['| ' + ' | '.join(esc[0]) + ' |',
                 '|' + '|'.join(['---'] + ['---:'] * len(runs)) + '|']
        lines += ['| ' + ' | '.join(row) + ' |' for row in esc[1:]]
        return '\n'.join(lines)
    widths = [max(len(row[i]) for row in [header, *body]) for i in range(len(header))]
    lines = ['  '.join([header[0].ljust(widths[0])]
                       + [c.rjust(wd) for c, wd in zip(header[1:], widths[1:], strict=True)])]
    lines.append('  '.join('-' * wd for wd in widths))
    for row in body:
        lines.append('  '.join([row[0].ljust(widths[0])]
                               + [c.rjust(wd) for c, wd in zip(row[1:], widths[1:], strict=True)]))
    return '\n'.join(lines)
