"""The compiled crossing loop (core/engines/fast_crossing.py) and the fast engine's warm-up.

``simulate`` runs a fast-engine crossing without a schedule in one compiled call per
1000 steps; ``compiled=False`` keeps the Python loop (``engines.step``, then
``node_displacements``, ``AccumulationTracker.update`` and the history per step), which
is the check: the two must agree bit for bit, history, summary and final state, on
cases with a convoy and hinges at their stops. The compiled loop is the coefficient
water's (``hydro.model: bem`` takes the Python loop), so every case starts from the
reference scenarios' coefficient files (``reference_*_coefficients.yaml``; the defaults
are bem). The warm-up test proves that after
``warm.warm_up()`` the node's and simulate's calls compile no new kernel signature (so no
tick or crossing pays a compile).
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from floating_bridge_twin.analysis.simulate import PROGRESS_EVERY_STEPS, compiled_loop, simulate
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.engines import fast, warm
from floating_bridge_twin.core.errors import InputError, NumericalError
from floating_bridge_twin.core.model import BridgeModel

ROOT = Path(__file__).resolve().parent.parent
CONVOY = yaml.safe_load((config_dir() / 'convoy_4x50t.yaml').read_text())['vehicles']


@pytest.fixture(scope='module', autouse=True)
def _compiled():
    warm.warm_up()


def _assert_same(a, b):
    """Every array of the two results equal to the bit, and the summaries equal but
    for the wall-clock fields."""
    for name in ('t', 'vehicle_x', 'disp'):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and x.tobytes() == y.tobytes(), name
    fa, fb = a.final_state, b.final_state
    for name in ('q', 'dq', 'stop_side', 'stop_impulse', 'extra_vehicles'):
        x, y = getattr(fa, name), getattr(fb, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name
    for name in ('t', 'vehicle_x', 'vehicle_speed', 'vehicle_mass', 'steps'):
        assert getattr(fa, name) == getattr(fb, name), name
    ra, rb = dict(a.summary['run']), dict(b.summary['run'])
    for key in ('wall_time_s', 'real_time_factor'):
        ra.pop(key), rb.pop(key)
    assert ra == rb
    assert {k: v for k, v in a.summary.items() if k != 'run'} == \
        {k: v for k, v in b.summary.items() if k != 'run'}


CASES = {
    # 4 x 50 t at 30.5 m spacing, entering at t = 0, on the 135 t bridge's play: a
    # convoy with hinges at their stops, over two chunk boundaries (2400 steps)
    'convoy_stops': ('reference_135t_coefficients.yaml', {},
                     dict(vehicles=CONVOY, speed_m_s=8.0, duration_s=2.4)),
    # the lone heavy vehicle on the bridge, no history kept (the sweep's way)
    'single_no_history': ('reference_135t_coefficients.yaml', {},
                          dict(start_x_m=20.0, duration_s=1.2, keep_history=False)),
    # footprint moving force, convoy rows of their own speeds and footprints
    'footprint_convoy': ('reference_50t_coefficients.yaml',
                         dict(vehicle_footprint=6.0, vehicle_model='moving_force'),
                         dict(vehicles=[{'mass': 40000.0, 'start_x': 15.0},
                                        {'mass': 20000.0, 'start_x': 2.0, 'speed': 6.0,
                                         'footprint': 3.0}], duration_s=1.5)),
}


@pytest.mark.parametrize('case', sorted(CASES))
def test_compiled_loop_equals_python_loop_bit_for_bit(case):
    """The compiled loop gives the Python loop's history (t, vehicle x, every node's
    displacement at every step), accumulation/min/max summary, hinge-stop count and
    final state (q, dq, sides, impulses, every vehicle row) bit for bit; the cases have
    hinges at their stops and, for the convoys, several vehicle rows."""
    cfg, model_kw, sim_kw = CASES[case]
    m = BridgeModel.from_yaml(config_dir() / cfg)
    if model_kw:
        m = m.replace(**model_kw)
    assert compiled_loop(m)
    py = simulate(m, compiled=False, **sim_kw)
    cc = simulate(m, compiled=True, **sim_kw)
    _assert_same(py, cc)
    assert py.summary['run']['max_hinges_at_stops'] > 0
    assert py.summary['max_accumulation_m'] > 0.0
    if 'vehicles' in sim_kw:
        assert cc.final_state.extra_vehicles.shape == (len(sim_kw['vehicles']) - 1, 5)


def test_progress_is_reported_per_chunk_as_in_the_python_loop():
    """Both loops tell progress the same simulated seconds at the same points (every
    PROGRESS_EVERY_STEPS steps, and the rest at the end), summing to the duration."""
    m = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml')
    calls = {False: [], True: []}
    for compiled in calls:
        simulate(m, duration_s=2.5, keep_history=False, compiled=compiled,
                 progress=calls[compiled].append)
    assert calls[True] == calls[False]
    steps = round(2.5 / m.dt)
    assert len(calls[True]) == -(-steps // PROGRESS_EVERY_STEPS)
    assert sum(calls[True]) == pytest.approx(2.5, abs=1e-12)


def test_failing_step_raises_as_the_python_loop():
    """A crossing that fails (1000 t parked on a bridge without hinge stops at the
    largest step, 50 ms: the chain folds within 0.5 s) raises the same NumericalError
    (message and simulated time of the failing step) from both loops."""
    m = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml').replace(dt=0.05,
                                                                           hinge_play=None)
    msgs = []
    for compiled in (False, True):
        with pytest.raises(NumericalError) as err:
            simulate(m, mass_kg=1.0e6, start_x_m=30.0, speed_m_s=0.0, duration_s=2.0,
                     keep_history=False, compiled=compiled)
        msgs.append(str(err.value))
    assert msgs[0] == msgs[1] and 'at t = 0.5' in msgs[0] and 'fast engine' in msgs[0]


def test_compiled_true_where_it_does_not_apply_is_a_clear_error():
    """compiled=True with the reference engine (or a schedule) is refused with a message
    naming the argument and what it needs; the reference engine runs the Python loop."""
    m = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml').replace(
        engine='reference')
    assert not compiled_loop(m)
    with pytest.raises(InputError, match='compiled=True needs solver.engine fast'):
        simulate(m, duration_s=0.01, compiled=True)
    with pytest.raises(InputError, match='compiled must be None, True or False'):
        simulate(m, duration_s=0.01, compiled='yes')
    assert not compiled_loop(m.replace(engine='fast'), schedule=lambda t: None)


#: Run in a fresh process (the signatures a process has compiled cannot be taken back):
#: warm_up, then what the node and simulate call, then the kernels' new signatures.
_SIGNATURE_RUN = r'''
import importlib, json, sys
import numpy as np
from numba.core.registry import CPUDispatcher
from floating_bridge_twin.core.engines import fast, step, warm
MODS = ('fast_crossing', 'fast_layout', 'fast_loads', 'fast_qp', 'fast_step_kernel', 'fast_sweep')

def signatures():
    out = {}
    for name in MODS:
        mod = importlib.import_module('floating_bridge_twin.core.engines.' + name)
        for key, val in vars(mod).items():
            if isinstance(val, CPUDispatcher):
                out[name + '.' + key] = [str(s) for s in val.signatures]
    return out

warm.warm_up()
before = signatures()
from floating_bridge_twin.analysis.prediction import predict
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.runtime.twin import Twin
from floating_bridge_twin.runtime.params import MUTABLE, PARAMS
from floating_bridge_twin.io.contract import TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED
m = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml')
res = simulate(m, duration_s=0.3)
simulate(m, duration_s=0.3, compiled=False, keep_history=False,
         vehicles=[{'mass': 5e4, 'start_x': 1.0}, {'mass': 5e4, 'start_x': -5.0}])
predict(m, res.final_state, horizon_s=0.2)
p = {x.name: x.default for x in PARAMS if x.name in MUTABLE}
p['vehicle_mass'] = 50000.0
tw = Twin(m, p, sim_time=True, log=lambda level, text: None)
t0 = 10**12
for k in range(30):
    now = t0 + k * 10**7
    tw.on_input(TOPIC_MASS, now, 50000.0, now)
    tw.on_input(TOPIC_SPEED, now, 5.0, now)
    tw.on_input(TOPIC_POSITION, now, 5.0 * k * 0.01, now, 'bridge')
    r = tw.tick(now)
    if r is not None:
        tw.end_tick(r, now)
assert tw.state.steps > 200, tw.state.steps
after = signatures()
json.dump({k: [s for s in v if s not in before.get(k, [])] for k, v in after.items()},
          sys.stdout)
'''


def test_warm_up_covers_every_signature_the_node_and_simulate_use():
    """In a fresh process, after warm.warm_up(), the reference config's crossing (the
    compiled loop, and the Python loop with a convoy), a prediction and 30 ticks of the
    runtime twin with a vehicle on the bridge add no signature to any fast kernel:
    warm_up compiles (or loads) everything those runs call, so none of them compiles."""
    out = subprocess.run([sys.executable, '-c', _SIGNATURE_RUN], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    new = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(new) >= 15                          # every kernel was looked at
    assert {k: v for k, v in new.items() if v} == {}


def test_compile_notice_checks_exactly_the_coefficient_kernels():
    """The compile-notice check (kernel_cache.cache_ready with COEFFICIENT_MODULES) names
    every kernel module warm_up() compiles, and with BEM_MODULES every fast_*.py module
    that defines a kernel; after warm_up() in this checkout the coefficient ones are all
    cached, so a process that never ran bem water starts without the notice."""
    import os
    from floating_bridge_twin.core.engines import kernel_cache as kc
    src = Path(fast.__file__).resolve().parent
    with_kernels = {p.stem for p in src.glob('fast_*.py') if '@njit' in p.read_text()}
    assert set(kc.COEFFICIENT_MODULES) | set(kc.BEM_MODULES) == with_kernels
    assert not set(kc.COEFFICIENT_MODULES) & set(kc.BEM_MODULES)
    if os.access(src, os.W_OK) or os.environ.get('NUMBA_CACHE_DIR'):
        assert kc.cache_ready(modules=kc.COEFFICIENT_MODULES) is True
