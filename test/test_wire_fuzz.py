"""Wire-level fuzzing of both nodes (``test/wire_fuzz.py``): no node dies, no NaN torque or
state is published, and valid messages after the garbage are still taken and answered.

A short run here (``DPF_WIRE_FUZZ_SECONDS``, default 6 s of rounds, a fixed seed); ``make
fuzz`` runs it for minutes with a new seed (``DPF_WIRE_FUZZ_SEED`` repeats a run; the seed is
printed). The EventsExecutor logs an exception that escapes a callback as FATAL and goes on
(the single-threaded one raises it out of ``spin_once``, ending the node): both count.
"""

from __future__ import annotations

import os
import random

import pytest
from wire_fuzz import run

pytestmark = pytest.mark.ros

SECONDS = float(os.environ.get('DPF_WIRE_FUZZ_SECONDS', '6'))
SEED = int(os.environ.get('DPF_WIRE_FUZZ_SEED', str(random.SystemRandom().randrange(2**31))
                          if 'DPF_WIRE_FUZZ_SECONDS' in os.environ else '20261218'))


@pytest.mark.timeout(int(3 * SECONDS) + 240)
def test_garbage_on_every_input_and_service_leaves_both_nodes_answering(ros_context, executor,
                                                                         capfd) -> None:
    findings = run(ros_context, executor, SECONDS, SEED)
    err = capfd.readouterr().err
    escaped = [line for line in err.splitlines()
               if '[FATAL]' in line or 'Traceback' in line or 'Exception in' in line]
    with capfd.disabled():
        print(f'\n{findings.summary()}; {len(escaped)} callback exceptions logged')
    assert findings.rounds >= 1 and findings.probes > findings.rounds
    assert not findings.failures, (findings.summary(), findings.failures)
    assert not escaped, escaped[:10]
