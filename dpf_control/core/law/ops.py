"""The few operations that differ between plain floats (one robot) and numpy arrays (a batch).

The control law is written once (:mod:`dpf_control.core.law.decoupling`,
:mod:`dpf_control.core.law.control_step`, :mod:`dpf_control.core.law.robust`): arithmetic
(``+ - * /``, ``abs``, comparisons, ``&``, ``|``) works on both, and the rest goes through an
``ops`` namespace, :data:`FLOAT_OPS` for :class:`~dpf_control.core.law.controller.Controller` or
:data:`ARRAY_OPS` for :class:`~dpf_control.core.law.batch_controller.BatchController`. The float
versions are the ``math`` functions and builtins (a numpy call on a float costs about ten times
more), so the scalar step stays fast.

Selections are ``ops.where(cond, a, b)``: both ``a`` and ``b`` are evaluated (a float
division in them must not divide by zero). Code that only needs one side for a plain ``True``
or ``False`` condition tests ``cond is False`` first, as robust.py does for its masks;
``ops.any(mask)`` says whether any robot needs a branch (loops run while it is true).
"""

from __future__ import annotations

import math
import operator
from types import SimpleNamespace
from typing import Any

import numpy as np


def _clip_float(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _where_float(cond: bool, a: Any, b: Any) -> Any:
    return a if cond else b


FLOAT_OPS = SimpleNamespace(
    array=False, clip=_clip_float, where=_where_float, tanh=math.tanh, arctan2=math.atan2,
    hypot=math.hypot, isfinite=math.isfinite, minimum=min, maximum=max, not_=operator.not_,
    arctan=math.atan, tan=math.tan, sqrt=math.sqrt, cos=math.cos, sin=math.sin, any=bool)
"""Operations on plain floats (one robot)."""


def _clip_array(x: np.ndarray, lo: Any, hi: Any) -> np.ndarray:
    return np.minimum(np.maximum(x, lo), hi)   # np.clip costs several times more


def _any_array(x: Any) -> bool:
    return bool(x.any()) if isinstance(x, np.ndarray) else bool(x)   # np.any costs far more


ARRAY_OPS = SimpleNamespace(
    array=True, clip=_clip_array, where=np.where, tanh=np.tanh, arctan2=np.arctan2,
    hypot=np.hypot, isfinite=np.isfinite, minimum=np.minimum, maximum=np.maximum,
    not_=np.logical_not, arctan=np.arctan, tan=np.tan, sqrt=np.sqrt, cos=np.cos, sin=np.sin,
    any=_any_array)
"""Operations on numpy arrays (a batch)."""
