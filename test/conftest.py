"""Shared fixtures: the ROS domain ids a test leases are released when it ends."""

from graphutil import leases_per_test
import pytest


@pytest.fixture(autouse=True)
def _release_domain_ids():
    """Release the domain ids :func:`graphutil.domain_id` leased during the test."""
    with leases_per_test():
        yield
