"""The ROS domain each pytest process takes (test/conftest.py): claimed with a file lock, so no
two processes running at once on one machine share one."""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
from pathlib import Path

import conftest

CLAIM = ('import sys; sys.path.insert(0, {test!r}); import conftest; '
         'print(conftest.DOMAIN_ID, flush=True); sys.stdin.read()')


def _claimer() -> subprocess.Popen:
    """Another process importing the conftest (as a second test run would): prints its id and
    holds it until its stdin closes."""
    test = str(Path(__file__).resolve().parent)
    return subprocess.Popen([sys.executable, '-c', CLAIM.format(test=test)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def test_this_process_runs_on_its_domain() -> None:
    assert os.environ['ROS_DOMAIN_ID'] == str(conftest.DOMAIN_ID)
    assert 1 <= conftest.DOMAIN_ID <= conftest.DOMAIN_COUNT


def test_processes_running_at_once_never_share_a_domain() -> None:
    first, second = _claimer(), _claimer()
    try:
        ids = {int(first.stdout.readline()), int(second.stdout.readline())}
    finally:
        for proc in (first, second):
            proc.communicate(input='', timeout=30)
    assert len(ids) == 2 and conftest.DOMAIN_ID not in ids
    assert all(1 <= i <= conftest.DOMAIN_COUNT for i in ids)


def test_a_domain_is_free_again_once_its_process_ends() -> None:
    holder = _claimer()
    held = int(holder.stdout.readline())
    holder.communicate(input='', timeout=30)
    lock = Path(conftest._HELD[0].name).parent / f'{held}.lock'
    with open(lock, 'a') as handle:     # the claim of an ended process is gone with it
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.flock(handle, fcntl.LOCK_UN)
