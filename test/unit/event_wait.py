"""Wait for an event of the system under test, never for a fixed time.

``wait_for(predicate)`` polls until ``predicate()`` is truthy and returns that value; the timeout
is generous (the host may stall tens of milliseconds) and only bounds a test that would hang.
"""
import time


def wait_for(predicate, timeout=20.0, what="condition", poll=0.0):
    """Poll ``predicate`` every ``poll`` s (0: back to back, e.g. when each poll is a frame exchange)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if poll:
            time.sleep(poll)
    raise AssertionError(f"{what} not reached within {timeout} s")
