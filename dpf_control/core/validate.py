"""Checks of numbers given by a user (parameters, scenario files, path specs, command lines).

One function, :func:`number`, turns a value into a ``float`` or raises an error that names what
was given and why it is refused. Each caller passes the exception type its users expect
(``ValueError`` for node parameters, ``ScenarioError``, ``PathError``,
``argparse.ArgumentTypeError``), so a bad value is reported in the caller's terms. Messages read
``<name> must be <condition>, got <value>``.

A ``bool`` is refused although Python treats it as an integer: ``yes`` in a YAML file is not a
speed. ``NaN`` is always refused; infinities only unless ``allow_inf``.

The plant package :mod:`dpf_sim` does not depend on :mod:`dpf_control`; its parameter classes
validate with the two small functions of :mod:`dpf_sim.params`.

>>> number('2.5', 'speed')
2.5
>>> number(-1, 'duration', positive=True)
Traceback (most recent call last):
...
ValueError: duration must be positive, got -1
"""

from __future__ import annotations

import math
from typing import Any


def number(value: Any, name: str, *, error: type[Exception] = ValueError,
           positive: bool = False, minimum: float | None = None, maximum: float | None = None,
           allow_inf: bool = False, unit: str = '') -> float:
    """``float(value)`` if it is a number within the given limits, else ``error(message)``.

    Args:
        value: A number or its text.
        name: What the value is, as the message names it (``'parameter k_p'``).
        error: The exception type raised.
        positive: The value must be > 0.
        minimum, maximum: Inclusive limits (an infinity passes ``maximum`` if ``allow_inf``).
        allow_inf: Accept ``inf`` and ``-inf``.
        unit: Appended to the limits in the message (``' s'``).
    """
    if isinstance(value, bool):
        raise error(f'{name} must be a number, got {value!r}')
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise error(f'{name} must be a number, got {value!r}') from None
    if math.isnan(out) or (math.isinf(out) and not allow_inf):
        raise error(f'{name} must be finite, got {value!r}')
    if positive and not out > 0.0:
        raise error(f'{name} must be positive, got {value!r}')
    if minimum is not None and out < minimum:
        raise error(f'{name} must be >= {minimum:g}{unit}, got {value!r}')
    if maximum is not None and out > maximum and not (allow_inf and math.isinf(out)):
        raise error(f'{name} must be <= {maximum:g}{unit}, got {value!r}')
    return out
