"""Helpers shared by the tests that run the twin as a separate process."""

import signal


def sigkill(proc, timeout_s: float = 10.0) -> None:
    """SIGKILL the child process ``proc`` (a subprocess.Popen) if it still runs, and reap
    it (waiting at most ``timeout_s`` s, then killing again)."""
    try:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def ros_domain() -> int:
    """A random ROS_DOMAIN_ID (1..101) from this pytest worker's own share of the range.

    Under ``pytest -n W`` (pytest-xdist) worker ``gw<w>`` draws only from the w-th of W
    disjoint slices, so twins started by two workers at once never discover each other;
    without xdist the whole range is used."""
    import os
    import random
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1') or 1)
    index = int(worker[2:]) if worker.startswith('gw') and worker[2:].isdigit() else 0
    lo = 1 + index * 101 // count
    hi = (index + 1) * 101 // count
    return random.randint(lo, max(lo, hi))
