"""``dpf_compare --tune``: every controller's main parameters tuned with the same effort.

Each controller of the list gets the same budget of candidate parameter sets: its own
overrides first (the defaults), then ``budget - 1`` drawn by a seeded random search over its
mode's :data:`SPACES` (uniform, or log-uniform for a scale parameter). Each candidate runs on
the *training* cases, scored by :func:`score`; the best set then runs, with the defaults, on
the disjoint *test* cases (:func:`split`: per family, a seeded half), which the report gives.
The same seed gives the same candidates, the same split and so the same tuned sets.

The objective (:func:`score`, lower is better) is the mean over the runs of

    FAIL (when the run does not succeed)
    + cte_rms_conv [cm] + speed_error_rms / 0.1 m/s + travel_time / T_ref

with ``T_ref`` the case's path length over its desired speed (``travel_time`` of a failed run
counts as ``2 T_ref``): a centimetre of cross-track, a tenth of a metre per second of speed
error and the time to the end as a fraction of the nominal time weigh alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from dpf_control.analysis.compare import Case, ControllerSpec

FAIL = 10.0
"""Score of a run that does not succeed (converge and reach the end)."""

Space = Mapping[str, tuple[float, float, bool]]
"""``{parameter: (low, high, log)}``: where a parameter is drawn (``log``: log-uniform)."""

_WHEEL_PI = {'wheel_pi.bandwidth': (3.0, 30.0, True)}
SPACES: dict[str, Space] = {
    'path_following': {'gains.torque_fraction': (0.2, 1.0, False)},
    'regulated_pure_pursuit': {
        'rpp.lookahead_time': (0.5, 3.0, False),
        'rpp.min_lookahead_dist': (0.2, 1.5, True),
        'rpp.max_lookahead_dist': (0.6, 4.0, True),
        'rpp.regulated_linear_scaling_min_radius': (0.5, 4.0, True),
        **_WHEEL_PI},
    'stanley': {'stanley.k': (0.5, 10.0, True), 'stanley.k_soft': (0.1, 3.0, True),
                **_WHEEL_PI},
    'mppi': {'mppi.temperature': (0.05, 1.0, True),
             'mppi.path_align_weight': (2.0, 40.0, True),
             'mppi.path_follow_weight': (1.0, 20.0, True),
             'mppi.path_angle_weight': (0.5, 10.0, True), **_WHEEL_PI},
}
"""The main parameters of each mode (trajectory tracking is not tuned)."""


class Tuned(NamedTuple):
    """One controller's tuning: the chosen overrides and the scores on both splits."""

    name: str
    overrides: dict[str, Any]
    train_default: float
    train_best: float
    test_default: float
    test_best: float
    candidates: int


def split(cases: Sequence[Case], seed: int) -> tuple[list[Case], list[Case]]:
    """``(train, test)``: in each family a seeded random half of the cases (at least one) is
    for training, the rest for testing (disjoint; a family of one case trains only)."""
    rng = np.random.default_rng(seed)
    train: list[Case] = []
    test: list[Case] = []
    families: dict[str, list[Case]] = {}
    for case in cases:
        families.setdefault(case.family, []).append(case)
    for family in sorted(families):
        group = families[family]
        order = rng.permutation(len(group))
        n = max(1, len(group) // 2)
        train += [group[i] for i in sorted(order[:n])]
        test += [group[i] for i in sorted(order[n:])]
    return train, test


def sample(space: Space, rng: np.random.Generator) -> dict[str, float]:
    """One candidate drawn from ``space`` (rpp's min lookahead kept at most its max)."""
    out = {}
    for name in sorted(space):
        low, high, log = space[name]
        value = (math.exp(rng.uniform(math.log(low), math.log(high))) if log
                 else rng.uniform(low, high))
        out[name] = round(float(value), 4)
    lo, hi = 'rpp.min_lookahead_dist', 'rpp.max_lookahead_dist'
    if lo in out and out[lo] > out[hi]:
        out[lo], out[hi] = out[hi], out[lo]
    return out


def nominal_time(case: Case) -> float:
    """``T_ref``: the path length over the desired speed at the start (s)."""
    return case.run.path.length / max(abs(case.run.speed_at(0.0)), 1e-3)


def score(rows: Sequence[Mapping[str, Any]], cases: Mapping[str, Case]) -> float:
    """The mean objective of the module docstring over ``rows`` (``cases`` by
    ``family/case``)."""
    total = 0.0
    for row in rows:
        t_ref = nominal_time(cases[f"{row['family']}/{row['case']}"])
        if not row['success']:
            total += FAIL + 2.0
            continue
        total += (100.0 * float(row['cte_rms_conv']) + float(row['speed_error_rms']) / 0.1
                  + float(row['travel_time']) / t_ref)
    return total / max(1, len(rows))


RunRows = Callable[[Sequence[Case], Sequence[ControllerSpec]], list[dict[str, Any]]]
"""Runs every controller on every case (:func:`~dpf_control.analysis.compare.run_all`)."""


def tune(cases: Sequence[Case], controllers: Sequence[ControllerSpec], budget: int, seed: int,
         run_rows: RunRows) -> list[Tuned]:
    """Tune each controller whose mode has a space (the others are left out) with ``budget``
    candidates on the training split; score the best and the defaults on the test split."""
    if budget < 1:
        raise ValueError(f'the budget must be at least 1 candidate, got {budget}')
    train, test = split(cases, seed)
    by_name = {f'{c.family}/{c.name}': c for c in cases}
    out = []
    for index, ctl in enumerate(controllers):
        space = SPACES.get(str(ctl.overrides.get('mode', 'path_following')))
        if not space:
            continue
        rng = np.random.default_rng([seed, index])
        candidates = [ControllerSpec(f'{ctl.name}#0', dict(ctl.overrides))]
        candidates += [ControllerSpec(f'{ctl.name}#{i}', {**ctl.overrides, **sample(space, rng)})
                       for i in range(1, budget)]
        rows = run_rows(train, candidates)
        scores = [score([r for r in rows if r['controller'] == c.name], by_name)
                  for c in candidates]
        best = int(np.argmin(scores))
        chosen = [candidates[0], candidates[best]] if best else [candidates[0]]
        test_rows = run_rows(test, chosen) if test else []
        test_scores = [score([r for r in test_rows if r['controller'] == c.name], by_name)
                       for c in chosen]
        out.append(Tuned(ctl.name, dict(candidates[best].overrides), scores[0], scores[best],
                         test_scores[0] if test else math.nan,
                         test_scores[-1] if test else math.nan, budget))
    return out


def tuned_yaml(results: Sequence[Tuned], seed: int, budget: int) -> str:
    """A controller file (``--controller-file``) of the tuned sets, with their scores."""
    lines = [f'# dpf_compare --tune {budget} --seed {seed}: each controller tuned with the same '
             'budget of', '# candidates on the training half of the suite; scores (lower is '
             'better, dpf_control/analysis/tune.py)', '# on the training and the test half: '
             'defaults -> tuned.', 'controllers:']
    for t in results:
        items = ', '.join(f'{k}: {v}' for k, v in t.overrides.items())
        lines.append(f'  {t.name}: {{{items}}}   # train {t.train_default:.3g} -> '
                     f'{t.train_best:.3g}, test {t.test_default:.3g} -> {t.test_best:.3g}')
    return '\n'.join(lines) + '\n'
