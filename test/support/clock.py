"""A clock the test moves by hand, for the loop cores that take their clock as an argument."""


class FakeClock:
    """A monotonic clock [s] the test moves by hand: ``clock.now = t`` or ``advance``."""

    def __init__(self, now: float = 100.0) -> None:
        """Start at ``now``."""
        self.now = now

    def __call__(self) -> float:
        """Return the time now."""
        return self.now

    def advance(self, seconds: float) -> None:
        """Move the clock on by ``seconds``."""
        self.now += seconds
