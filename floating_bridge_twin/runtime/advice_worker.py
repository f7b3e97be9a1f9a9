"""Speed advice computed in a separate process, on the machine's other core.

:func:`predict.advise` on the live bridge cost ~0.25 s of CPU at N = 15 and ~1.5 s at
N = 1000 as a bisection over 3 s Python predictions (the ensemble search that replaced
it is 11-28x cheaper at N = 15, benchmarks/README.md). Time-sliced inside the node's tick it gets
a fifth of one core, so at N = 1000 an advice is ~7 s old when it is published; it also
adds ~2 ms to every tick. An :class:`AdviceWorker` runs the same function, unchanged,
in a child process with its own interpreter (no GIL shared with the node's tick): the
node hands it a copy of the state when it is idle and picks the result up, without
blocking, in a later tick.

The child is started with ``spawn`` (never ``fork``: the parent runs middleware threads)
and serves one request at a time over a pipe: ``(state, keyword arguments)`` in,
``('ok', Advice)`` or ``('error', message)`` out. It exits when the pipe closes, so a
parent that dies (even by SIGKILL) leaves no worker behind; it ignores SIGINT (a
Ctrl-C in the terminal reaches the node, which closes the pipe). No rclpy here.
"""

from __future__ import annotations

import dataclasses
import os
import signal

from floating_bridge_twin.core.errors import BridgeTwinError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import State
from floating_bridge_twin.runtime.child_worker import ChildWorker

__all__ = ['AdviceWorker']

#: niceness the child adds to itself: on a busy machine the node's tick, the recorder
#: and the middleware get the CPU first, and the advice waits
WORKER_NICE = 10


def _serve(conn, model_dict: dict) -> None:
    """The child's loop: one advice per request until the pipe closes or None comes."""
    # imported here, in the child: its own import of the prediction code
    from floating_bridge_twin.analysis.prediction import AdviceJob, cached_table, table_for
    # Ctrl-C reaches the whole process group: the child leaves it to the node, which
    # then closes the pipe (no KeyboardInterrupt traceback from here)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(WORKER_NICE)                  # the node's tick and its peers come first
    except OSError:
        pass
    model = BridgeModel.from_dict(model_dict, source='advice worker')
    parent = os.getppid()
    handed = set()                            # masses whose table went to the parent

    def orphaned() -> bool:
        # the parent died (reparented) or closed the pipe (EOF or None pending): stop
        # a long computation instead of finishing it for nobody
        return os.getppid() != parent or conn.poll(0)

    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        state, kw = msg
        build = None
        try:
            if kw.get('limits') is not None and kw.get('table') is None:
                # class-based advice: the static table of this mass, built once here,
                # after answering (the first advice goes out without the excess)
                tbl = cached_table(model, state.vehicle_mass)
                if tbl is None:
                    build = state.vehicle_mass
                kw = {**kw, 'table': tbl}
            job = AdviceJob(model, state, **kw)
            while job.run(200) is None:
                if orphaned():
                    return
            res = job.result
            tbl = kw.get('table')
            if tbl is not None and state.vehicle_mass not in handed:
                # the node's crossing class needs the same table: sent once per mass,
                # so the node never builds it in its ticks
                handed.add(state.vehicle_mass)
                res = dataclasses.replace(res, static_table=tbl)
            out = ('ok', res)
        except BridgeTwinError as err:
            out = ('error', f'{type(err).__name__}: {err}')
        except Exception as err:              # noqa: BLE001 - reported, the node goes on
            out = ('error', f'unexpected {type(err).__name__}: {err}')
        try:
            conn.send(out)
        except (EOFError, OSError):
            return
        if build is not None:
            try:
                tbl = table_for(model, build, build=False)
                for i, _ in enumerate(tbl.fill()):
                    # only the parent's death here: a request that arrives meanwhile
                    # waits in the pipe (a close, None or EOF, is read after the build)
                    if i % 20 == 0 and os.getppid() != parent:
                        return
            except BridgeTwinError:
                pass                          # the next advice goes on without it


class AdviceWorker(ChildWorker):
    """One child process computing :func:`predict.advise` for ``model``.

    ``submit(state, **kw)`` starts a request when none is in flight (returns False
    otherwise); ``poll()`` returns the finished ``('ok', Advice)`` or
    ``('error', message)`` once, else None; ``busy`` says whether a request is in flight;
    ``close()`` is idempotent (also on exit of a ``with`` block).
    """

    label = 'advice worker'

    def __init__(self, model: BridgeModel):
        super().__init__(_serve, (model.to_dict(),), 'twin-advice')

    def submit(self, state: State, **kw) -> bool:
        """Send a copy of ``state`` (and advise()'s keyword arguments) to the child."""
        if self._closed:
            raise BridgeTwinError('AdviceWorker.submit after close()')
        if self.busy:
            return False
        self._conn.send((state.copy(), kw))
        self._sent()
        return True
