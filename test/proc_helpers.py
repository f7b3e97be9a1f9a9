"""Helpers shared by the tests that run the twin as a separate process, or in a private
rclpy context of the test process (:class:`TwinContext`, the base of test_node's ``Rig``
and test_node_lifecycle's ``Spinning``)."""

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


class TwinContext:
    """A private rclpy context with a twin node of class ``cls`` (``overrides``: a dict
    name -> value, or a list of rclpy Parameters) and a peer node ``peer_name`` for the
    test's publishers, subscriptions and clients, both on one SingleThreadedExecutor
    (``executor``). A constructor that fails part-way releases what it built;
    :meth:`close` stops the executor, destroys both nodes and shuts the context down."""

    def __init__(self, cls, overrides=(), peer_name='twin_test'):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.twin = self.peer = None
        params = ([Parameter(k, value=v) for k, v in overrides.items()]
                  if isinstance(overrides, dict) else list(overrides))
        try:
            self.twin = cls(context=self.ctx, parameter_overrides=params)
            self.peer = rclpy.create_node(peer_name, context=self.ctx)
            self.executor.add_node(self.twin)
            self.executor.add_node(self.peer)
        except BaseException:
            self.close()
            raise

    def close(self, timeout_s: float = 2.0) -> None:
        import rclpy
        try:
            self.executor.shutdown(timeout_sec=timeout_s)
            if self.twin is not None:
                self.twin.destroy_node()
            if self.peer is not None:
                self.peer.destroy_node()
        finally:
            if self.ctx.ok():
                rclpy.shutdown(context=self.ctx)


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
