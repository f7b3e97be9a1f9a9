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
