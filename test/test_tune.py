"""``dpf_compare --tune`` (:mod:`dpf_control.analysis.tune`): the split, the search and the
objective, with a stand-in for the simulations and once on the real core."""

from __future__ import annotations

import math

import pytest
import yaml

from dpf_control.analysis import tune
from dpf_control.analysis.compare import ControllerSpec, load_cases
from dpf_control.analysis.resources import config_dir

CASES = load_cases(sorted((config_dir() / 'benchmark').glob('*.yaml')),
                   ['tight_arcs', 'off_path'], 6)


def test_split_is_disjoint_per_family_and_seeded() -> None:
    train, test = tune.split(CASES, 3)
    names = lambda cs: {(c.family, c.name) for c in cs}  # noqa: E731
    assert not names(train) & names(test)
    assert names(train) | names(test) == names(CASES)
    for family in ('tight_arcs', 'off_path'):
        assert sum(c.family == family for c in train) == 3
    assert names(tune.split(CASES, 3)[0]) == names(train)
    assert names(tune.split(CASES, 4)[0]) != names(train)


def test_samples_stay_in_their_space() -> None:
    import numpy as np
    rng = np.random.default_rng(0)
    for mode, space in tune.SPACES.items():
        for _ in range(50):
            s = tune.sample(space, rng)
            for name, (low, high, _) in space.items():
                assert low - 1e-4 <= s[name] <= high + 1e-4, (mode, name)
            if 'rpp.min_lookahead_dist' in s:
                assert s['rpp.min_lookahead_dist'] <= s['rpp.max_lookahead_dist']


def _row(case, controller: str, ok: bool, cte: float) -> dict:
    return {'family': case.family, 'case': case.name, 'controller': controller, 'success': ok,
            'cte_rms_conv': cte, 'speed_error_rms': 0.05, 'travel_time': 10.0}


def test_score_by_hand() -> None:
    a, b = CASES[0], CASES[1]
    by_name = {f'{c.family}/{c.name}': c for c in CASES}
    rows = [_row(a, 'x', True, 0.004), _row(b, 'x', False, math.nan)]
    expected = ((0.4 + 0.5 + 10.0 / tune.nominal_time(a)) + (tune.FAIL + 2.0)) / 2
    assert tune.score(rows, by_name) == pytest.approx(expected)


def test_same_budget_best_on_train_reported_on_test() -> None:
    """A stand-in for the runs whose cross-track grows with |k - 3|: the search finds the
    candidate nearest k = 3, every controller gets the budget, the test runs are the held-out
    half and the default and the chosen set only."""
    calls: list[tuple[int, list[str]]] = []
    seen: list[list[float]] = []

    def run_rows(cases, controllers):
        calls.append((len(cases), [c.name for c in controllers]))
        seen.append([float(c.overrides.get('stanley.k', 2.5)) for c in controllers])
        out = []
        for case in cases:
            for c in controllers:
                k = float(c.overrides.get('stanley.k', 2.5))
                out.append(_row(case, c.name, True, 0.001 * (1.0 + abs(k - 3.0))))
        return out

    controllers = [ControllerSpec('stanley', {'mode': 'stanley'}),
                   ControllerSpec('robust', {'mode': 'path_following'}),
                   ControllerSpec('tracking', {'mode': 'trajectory_tracking'})]
    results = tune.tune(CASES, controllers, 6, 1, run_rows)
    assert [r.name for r in results] == ['stanley', 'robust']       # tracking is not tuned
    assert [len(names) for n, names in calls[::2]] == [6, 6]        # the same budget
    assert all(n == 6 for n, _ in calls)                            # half of 12 each time
    st = results[0]
    assert st.train_best <= st.train_default
    nearest = min(seen[0], key=lambda k: abs(k - 3.0))
    assert st.overrides.get('stanley.k', 2.5) == nearest
    again = tune.tune(CASES, controllers, 6, 1, run_rows)
    assert again == results                                        # reproducible
    text = tune.tuned_yaml(results, 1, 6)
    parsed = yaml.safe_load(text)['controllers']
    assert parsed['stanley'] == st.overrides
    with pytest.raises(ValueError):
        tune.tune(CASES, controllers, 0, 1, run_rows)


def test_tune_runs_on_the_core(tmp_path) -> None:
    from dpf_control.tools.compare import main
    out = tmp_path / 'tune'
    assert main(['--families', 'tight_arcs', '--limit', '2', '--controllers', 'stanley',
                 '--tune', '2', '--seed', '5', '--workers', '1', '--out', str(out),
                 '--quiet']) == 0
    tuned = yaml.safe_load((out / 'tuned.yaml').read_text())['controllers']
    assert set(tuned) == {'stanley'} and tuned['stanley']['mode'] == 'stanley'


def test_shipped_tuned_sets_load() -> None:
    from dpf_control.analysis.compare import case_config, load_controllers
    specs = load_controllers(config_dir() / 'compare_tuned.yaml')
    assert {s.name for s in specs} == {'robust', 'rpp', 'stanley'}
    for spec in specs:
        case_config(CASES[0], spec)          # every set is a valid configuration
