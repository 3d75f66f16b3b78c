"""The simulator's health for ``/diagnostics`` (pure: the node wraps it in a message).

Over the report window (the commands since the previous report):

- ERROR: commands from two senders answered the same state (two controllers drive the robot);
- WARN: malformed torque commands were rejected, or stamped commands were ignored (an answer
  to a state answered already, replaced by a reset, or not sent yet);
- OK otherwise: the mode and the simulated time, or that ``stop_time`` was reached.

Levels as ``diagnostic_msgs/DiagnosticStatus`` numbers them: 0 OK, 1 WARN, 2 ERROR.
"""

from __future__ import annotations

from typing import NamedTuple

OK, WARN, ERROR = 0, 1, 2

DEFAULT_PERIOD = 1.0
"""Default of the ``diagnostics_period`` parameter (wall s; 0 disables the reports)."""


class Counters(NamedTuple):
    """The simulator's command counters (totals since start)."""

    rejected: int
    ignored: int
    conflicting: int


class SimStatus(NamedTuple):
    level: int
    message: str
    values: dict[str, str]


def simulator_status(now: Counters, before: Counters, *, mode: str, sim_time: float,
                     steps: int, stopped: bool) -> SimStatus:
    """The report for the window between the counters ``before`` and ``now``."""
    rejected, ignored, conflicting = (a - b for a, b in zip(now, before, strict=True))
    errors, warnings = [], []
    if conflicting:
        errors.append(f'{conflicting} commands from a second controller answering the same '
                      'states')
    if rejected:
        warnings.append(f'{rejected} malformed torque commands rejected')
    if ignored:
        warnings.append(f'{ignored} commands ignored (a state answered already or not sent '
                        'yet)')
    if errors:
        level, message = ERROR, '; '.join(errors + warnings)
    elif warnings:
        level, message = WARN, '; '.join(warnings)
    elif stopped:
        level, message = OK, f'stopped at stop_time, t = {sim_time:.3f} s'
    else:
        level, message = OK, f'{mode}, t = {sim_time:.3f} s'
    values = {'mode': mode, 'sim_time': f'{sim_time:.9g}', 'steps': str(steps),
              'stopped': str(stopped).lower(),
              'rejected_commands': str(now.rejected), 'ignored_commands': str(now.ignored),
              'conflicting_commands': str(now.conflicting),
              'window_rejected': str(rejected), 'window_ignored': str(ignored),
              'window_conflicting': str(conflicting)}
    return SimStatus(level, message, values)
