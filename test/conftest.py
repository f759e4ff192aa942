"""Shared fixtures: the ROS domain ids a test leases are released when it ends."""

import signal

from graphutil import leases_per_test
import pytest

# The graph tests stop ``resonant-ctrl run`` and the nodes with SIGINT, as Ctrl-C does. A test
# run started with SIGINT ignored (a background job of a shell without job control: a CI
# script, ``make test &``) would pass that on to every process it starts, and Python keeps an
# inherited SIG_IGN: the SIGINT would do nothing and each such stop time out after 60 s.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(autouse=True)
def _release_domain_ids():
    """Release the domain ids :func:`graphutil.domain_id` leased during the test."""
    with leases_per_test():
        yield
