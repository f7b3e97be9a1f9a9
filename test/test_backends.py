"""Compute back-ends (issue 15): a sweep on a 2-worker Dask LocalCluster equals the local
processes' bit for bit, each worker loads the fast kernels once from the shared numba
cache, a worker with other code is refused, progress bars count the tasks, and bad
arguments or an unreachable scheduler give one clear error.

One LocalCluster (two worker processes) serves the Dask tests; the crossings are tiny
(3 pontoons, dt 10 ms, about 3 s of simulated time each)."""

import json
import math
import shutil
import socket

import pytest
import yaml

from floating_bridge_twin.analysis.backends import (LocalBackend, make_backend,
                                                    parse_address, runtime_identity)
from floating_bridge_twin.analysis.sweep import sweep
from floating_bridge_twin.cli.main import main
from floating_bridge_twin.core.engines import kernel_cache
from floating_bridge_twin.core.errors import BackendError, InputError
from floating_bridge_twin.core.model import BridgeModel

SPEEDS, MASSES = [8.0, 12.0], [20000.0, 50000.0]


def _tiny():
    return BridgeModel.from_yaml('msg_config/reference_50t_coefficients.yaml').replace(pontoons=3, dt=0.01)


def _physics(rows):
    """The rows without the one column that is a measurement of this machine."""
    return [{k: v for k, v in r.items() if k != 'wall_time_s'} for r in rows]


@pytest.fixture(scope='module')
def shared_cache(tmp_path_factory):
    """A numba cache directory holding today's fast kernels: the package's own cache
    (compiled or loaded here first) copied to where numba looks under NUMBA_CACHE_DIR."""
    from floating_bridge_twin.core.engines import warm
    warm.warm_up()
    root = tmp_path_factory.mktemp('numba_cache')
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv('NUMBA_CACHE_DIR', str(root))
        dest = kernel_cache.numba_cache_dir()
    src = kernel_cache.numba_cache_dir()
    dest.mkdir(parents=True)
    for f in list(src.glob('fast_*.nb[ic]')) + [src / kernel_cache.STAMP_NAME]:
        shutil.copy2(f, dest / f.name)
    return root, dest


@pytest.fixture(scope='module')
def cluster(shared_cache):
    """A Dask back-end on a LocalCluster of two worker processes started by it, their
    numba cache the shared directory."""
    with make_backend('dask', workers=2, cache_dir=str(shared_cache[0])) as b:
        yield b


def test_dask_cluster_sweep_equals_local_bit_for_bit(cluster, capsys, tmp_path):
    """The 2 x 2 sweep on the 2-worker LocalCluster, by ``floating-bridge-twin sweep
    --backend dask --address HOST:PORT`` attached to that cluster's scheduler, and on two
    local processes: the same rows in grid order, every number equal bit for bit (only
    wall_time_s differs); the points differ from each other (a sweep that returned one
    row four times would fail). The forced progress bar counts the four runs on stderr."""
    m = _tiny()
    rows = sweep(m, SPEEDS, MASSES, node=2, backend=cluster, progress=True)
    assert '4/4' in capsys.readouterr().err
    local = sweep(m, SPEEDS, MASSES, node=2, workers=2)
    assert _physics(rows) == _physics(local)
    assert [(r['mass_kg'], r['speed_m_s']) for r in rows] == \
        [(mm, v) for mm in MASSES for v in SPEEDS]
    assert len({r['node_accumulation_m'] for r in rows}) == 4
    assert rows[3]['max_accumulation_m'] > 0.0
    cfg = tmp_path / 'tiny.yaml'
    cfg.write_text(yaml.safe_dump(m.to_dict()))
    host_port = cluster.address.split('://', 1)[1]
    assert main(['sweep', str(cfg), '--speeds', '8,12', '--masses', '20000,50000',
                 '--node', '2', '--backend', 'dask', '--address', host_port,
                 '--out', str(tmp_path / 'out'), '--progress', 'off']) == 0
    out = capsys.readouterr()
    assert _physics(json.loads(out.out)['rows']) == _physics(local)
    assert out.err == ''


def test_each_worker_warms_up_once_from_the_shared_cache(cluster, shared_cache):
    """After a warm-up, each of the two worker processes (distinct pids) reports the
    shared directory as its kernels' cache, loaded the step kernel from it (cache hits)
    and compiled nothing (no cache misses), and runs this process's package sources,
    numpy and numba."""
    cluster.map(abs, [1.0], warm_up=True)
    info = cluster.workers_info()
    assert len(info) == 2 and len({i['pid'] for i in info.values()}) == 2
    mine = runtime_identity()
    for i in info.values():
        assert i['cache_dir'] == str(shared_cache[1])
        assert {k: i[k] for k in mine} == mine

    def report():
        from floating_bridge_twin.core.engines.fast_step_kernel import step_kernel
        s = step_kernel.stats
        return s.cache_path, sum(s.cache_hits.values()), sum(s.cache_misses.values())
    for path, hits, misses in cluster.client.run(report).values():
        assert (path, misses) == (str(shared_cache[1]), 0) and hits >= 1


def test_worker_with_other_code_is_refused_and_task_errors_reach_the_caller(cluster):
    """A setup plugin expecting other package sources fails on the workers with a
    BackendError naming the worker; a task's own exception (sqrt of -1) is raised to the
    caller by the Dask back-end, as by the local one."""
    from floating_bridge_twin.analysis.dask_backend import WorkerSetup
    plugin = WorkerSetup({**runtime_identity(), 'package_sha256': '0' * 64}, False, None)
    try:
        with pytest.raises(BackendError, match="dask worker tcp://.*not the client's code"):
            cluster.client.register_plugin(plugin, name='fbt-test-mismatch')
    finally:
        cluster.client.unregister_worker_plugin('fbt-test-mismatch')
    with pytest.raises(ValueError, match='math domain error'):
        cluster.map(math.sqrt, [4.0, -1.0])
    with pytest.raises(ValueError, match='math domain error'):
        LocalBackend(2).map(math.sqrt, [4.0, -1.0])


def test_local_progress_bar_on_request_and_on_terminals_only(capsys):
    """Two local processes map in task order; with progress=True the bar on stderr ends
    at 3/3, with the default (None) nothing is drawn on a stderr that is no terminal."""
    assert LocalBackend(2).map(abs, [-1.0, -2.0, -3.0], progress=True) == [1.0, 2.0, 3.0]
    assert '3/3' in capsys.readouterr().err
    assert LocalBackend(2).map(abs, [-4.0, -5.0]) == [4.0, 5.0]
    assert capsys.readouterr().err == ''


def test_bad_backend_arguments_name_the_argument(tmp_path, capsys):
    """Unknown back-end, address without dask, workers with an address, non-positive
    workers and malformed addresses raise InputError naming the argument; the CLI
    prints one line and exits 2; an address without a scheduler is a BackendError
    naming it after the timeout."""
    with pytest.raises(InputError, match='backend'):
        make_backend('spark')
    with pytest.raises(InputError, match='address'):
        make_backend('local', address='10.0.0.5:8786')
    with pytest.raises(InputError, match='workers'):
        make_backend('dask', address='10.0.0.5:8786', workers=2)
    with pytest.raises(InputError, match='workers'):
        make_backend('local', workers=0)
    for bad in ('10.0.0.5', 'host:port', ':8786', 'h:70000'):
        with pytest.raises(InputError, match='address'):
            parse_address(bad)
    assert parse_address('10.0.0.5:8786') == 'tcp://10.0.0.5:8786'
    assert parse_address('tls://sched.example:8786') == 'tls://sched.example:8786'
    with pytest.raises(InputError, match='workers'):
        sweep(_tiny(), [8.0], [1000.0], node=2, workers=2, backend=LocalBackend(1))
    assert main(['sweep', 'msg_config/reference_50t_coefficients.yaml', '--speeds', '8', '--masses', '1',
                 '--address', 'nohost', '--out', str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'address' in err and 'Traceback' not in err
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]           # closed when the block ends: nobody listens
    with pytest.raises(BackendError, match=f'127.0.0.1:{port}'):
        make_backend('dask', address=f'127.0.0.1:{port}', timeout_s=1.0)
