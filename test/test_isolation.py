"""The ROS domain each pytest process takes (test/conftest.py): one per xdist worker."""

from __future__ import annotations

import os

import conftest


def test_xdist_workers_of_one_run_get_distinct_domains(monkeypatch) -> None:
    monkeypatch.setenv('PYTEST_XDIST_WORKER_COUNT', '4')
    ids = []
    for worker in range(4):
        monkeypatch.setenv('PYTEST_XDIST_WORKER', f'gw{worker}')
        ids.append(conftest._domain_id())
    assert len(set(ids)) == 4
    assert all(1 <= i <= conftest.DOMAIN_COUNT for i in ids)


def test_this_process_runs_on_its_domain() -> None:
    assert os.environ['ROS_DOMAIN_ID'] == str(conftest.DOMAIN_ID)
    assert 1 <= conftest.DOMAIN_ID <= conftest.DOMAIN_COUNT


def test_a_plain_run_takes_its_pid(monkeypatch) -> None:
    monkeypatch.delenv('PYTEST_XDIST_WORKER', raising=False)
    assert conftest._domain_id() == 1 + os.getpid() % conftest.DOMAIN_COUNT
