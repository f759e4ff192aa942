"""
What a realtime run's result must say: tracked within bounds, or failed and named the cause.

A realtime graph on a loaded 2-core machine can still miss its deadlines (docs/performance.md,
"Realtime with the ROS tools beside it"). How often is a benchmark's figure
(``bench/introspection.py``, ``bench/realtime_loop.py``); what a test checks is the
correctness of the verdict: a run that exits 0 tracked (every loop >= 2 within ``bound_mm``,
no stale input before the simulator finished), and a run that did not track exits non-zero
and says why.
"""

from __future__ import annotations

import re
from typing import Sequence

from resonant_ctrl.status import before_finished, STALE_INPUT

#: What ``resonant-ctrl run`` prints when a realtime run did not do its job.
FAILED = re.compile(r'\[run\] FAILED: the (realtime loop did not track|simulated arm did not '
                    r'keep the wall clock)|the run did not keep the wall clock')


def check_realtime_verdict(code: int, output: str, loops_mm: Sequence[float],
                           bound_mm: float) -> bool:
    """
    Assert that the run's verdict matches its figures; return whether it tracked.

    ``loops_mm`` is the recorded Table 1 (max tip error per loop), ``code`` the exit code.
    """
    if code == 0:
        assert '[run] realtime tracking within its model' in output, output[-3000:]
        assert not STALE_INPUT.search(before_finished(output)), output[-5000:]
        assert max(loops_mm[1:]) <= bound_mm, (loops_mm, output[-3000:])
        return True
    assert FAILED.search(output), output[-5000:]
    return False
