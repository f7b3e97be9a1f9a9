"""simulate()'s per-step observer: the one crossing loop the truth runs share.

``run_truth`` (analysis/estimation/truth_run.py) samples its sensors through
``simulate(observer=...)`` instead of a copy of the loop; these tests prove the hook sees
every step once, in order, with the state at the step's end and the step's mean
acceleration, and that observing changes nothing (the observed Python loop equals the
compiled loop bit for bit, hinges at their stops included).
"""

import numpy as np
import pytest

from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.engines import step, warm
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state

#: A coefficient-water scenario (the compiled loop applies to it).
CONFIG = config_dir() / 'reference_50t_coefficients.yaml'


@pytest.fixture(scope='module')
def model():
    warm.warm_up()
    return BridgeModel.from_yaml(CONFIG).replace(pontoons=5, vehicle_start_x=-3.0,
                                                 vehicle_speed=6.0, vehicle_mass=65000.0)


def test_observer_sees_every_step_and_changes_nothing(model):
    """Observed: steps 1..n once each in order, t = state.t of the history row i, q and
    vehicle_x equal to the history; ddq equals (dq_i - dq_{i-1}) / dt recorded from the
    observed dq (to the bit: the same expression); the observed run's history and final
    state equal the compiled loop's bit for bit, on a crossing where hinges reach their
    stops (the impulses are in ddq: its largest entry is > 10 times the median)."""
    seen = []

    def obs(i, state, ddq):
        seen.append((i, state.t, state.q.copy(), state.dq.copy(), ddq.copy(), state.vehicle_x))

    dur = 2.0
    res = simulate(model, duration_s=dur, observer=obs)
    ref = simulate(model, duration_s=dur)                  # compiled loop
    n = int(round(dur / model.dt))
    assert [s[0] for s in seen] == list(range(1, n + 1))
    for name in ('t', 'vehicle_x', 'disp'):
        np.testing.assert_array_equal(getattr(res, name), getattr(ref, name))
    np.testing.assert_array_equal(res.final_state.q, ref.final_state.q)
    np.testing.assert_array_equal(res.final_state.dq, ref.final_state.dq)
    assert ref.summary['run']['max_hinges_at_stops'] > 0
    assert res.summary['run']['max_hinges_at_stops'] == ref.summary['run']['max_hinges_at_stops']
    t = np.array([s[1] for s in seen])
    np.testing.assert_array_equal(t, res.t[1:])
    np.testing.assert_array_equal([s[5] for s in seen], res.vehicle_x[1:])
    dq = np.array([np.zeros(model.n_coordinates)] + [s[3] for s in seen])
    ddq = np.array([s[4] for s in seen])
    np.testing.assert_array_equal(ddq, (dq[1:] - dq[:-1]) / model.dt)
    a = np.abs(ddq[:, 2:]).max(axis=1)
    assert a.max() > 10 * np.median(a)
    # the state handed over is the state after step i: re-step from the equilibrium
    st = equilibrium_state(model)
    for i in range(1, 4):
        step(model, st)
        np.testing.assert_array_equal(st.q, seen[i - 1][2])


def test_observer_with_compiled_true_or_not_callable_is_a_clear_error(model):
    """compiled=True with an observer (the compiled loop has no per-step call back), or an
    observer that is not callable: an InputError naming it, before any step."""
    with pytest.raises(InputError, match='observer'):
        simulate(model, duration_s=0.1, compiled=True, observer=lambda i, s, a: None)
    with pytest.raises(InputError, match='observer must be a callable'):
        simulate(model, duration_s=0.1, observer=3)
