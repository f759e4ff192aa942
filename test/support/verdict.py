"""
What a realtime run's result must say: tracked within bounds, or failed and named the cause.

A realtime graph on a loaded 2-core machine can still miss its deadlines (docs/performance.md,
"Realtime with the ROS tools beside it"). How often is a benchmark's figure
(``bench/introspection.py``, ``bench/realtime_loop.py``); what a test checks is the
correctness of the verdict. A run that exits 0 tracked: its printed per-loop figures are the
recorded Table 1 that the test computed itself, each loop within
:data:`~resonant_ctrl.study.model_check.REALTIME_ERROR_FACTOR` times the model figure printed
beside it, every loop >= 2 within the test's own ``bound_mm``, and no stale input before the
simulator finished. A run that did not track exits non-zero and says why.
"""

from __future__ import annotations

import re
from typing import Sequence

import pytest
from resonant_ctrl.status import before_finished, STALE_INPUT
from resonant_ctrl.study.model_check import REALTIME_ERROR_FACTOR

#: What ``resonant-ctrl run`` prints when a realtime run did not do its job.
FAILED = re.compile(r'\[run\] FAILED: the (realtime loop did not track|simulated arm did not '
                    r'keep the wall clock)|the run did not keep the wall clock')

_TRACKED = re.compile(r'^\[run\] realtime tracking within its model: (.*)$', re.M)
_LOOP = re.compile(r'loop (\d+) (\S+) mm \(model (\S+)\)')


def printed_loops(output: str) -> list[tuple[float, float]]:
    """Return the (measured, model) max tip error per loop [mm] a passing run printed."""
    found = _TRACKED.search(output)
    assert found, output[-3000:]
    loops = [(int(k), float(got), float(model)) for k, got, model in _LOOP.findall(found[1])]
    assert [k for k, _, _ in loops] == list(range(1, len(loops) + 1)), found[0]
    return [(got, model) for _, got, model in loops]


def check_realtime_verdict(code: int, output: str, loops_mm: Sequence[float],
                           bound_mm: float) -> bool:
    """
    Assert that the run's verdict matches its figures; return whether it tracked.

    ``loops_mm`` is the recorded Table 1 (max tip error per loop) as the test computed it,
    ``code`` the exit code, ``bound_mm`` the test's own bound on every loop from the second.
    """
    if code == 0:
        printed = printed_loops(output)
        # Loops after a run-time path switch are not modelled, and the run says so.
        unchecked = '[run] not checked against the model' in output
        assert len(printed) == len(loops_mm) or unchecked and len(printed) < len(loops_mm), (
            printed, loops_mm)
        for (got, model), recorded in zip(printed, loops_mm):
            # 4 significant digits printed.
            assert got == pytest.approx(recorded, rel=1e-3), (printed, loops_mm)
            assert recorded <= REALTIME_ERROR_FACTOR * model * (1 + 1e-3), (printed, loops_mm)
        assert not STALE_INPUT.search(before_finished(output)), output[-5000:]
        assert all(error <= bound_mm for error in loops_mm[1:]), (loops_mm, output[-3000:])
        return True
    assert FAILED.search(output), output[-5000:]
    return False
