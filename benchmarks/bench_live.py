"""Cost of the live views per markers tick (issue 16, item 7): building and logging the
Foxglove SceneUpdate and the rerun frame from one tick's outputs, at N = 15 and 1000.

    .venv/bin/python benchmarks/bench_live.py

Prints, per N, the wall time (ms, best of 30; rerun: mean of 50, it sends in batches) of: ``live_frame`` (the geometry, always paid while a
view is on), ``FoxgloveLive.scene_update`` (paid only while a client subscribes) and its
``encode()``, and ``RerunLive.scene`` (to a file sink). Results in benchmarks/README.md.
"""

import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import rerun as rr

from floating_bridge_twin.runtime.wave_detector import WaveDetector
from floating_bridge_twin.core.kinematics import chain_geometry
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state
from floating_bridge_twin.viz.foxglove_live import FoxgloveLive
from floating_bridge_twin.viz.live import live_frame
from floating_bridge_twin.viz.rerun_live import RerunLive


def _best_ms(fn, n=30):
    best = float('inf')
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def _mean_ms(fn, n=50):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e3


def main():
    for n in (15, 1000):
        m = BridgeModel(pontoons=n)
        st = equilibrium_state(m, vehicle_x=0.4 * m.bridge_length, vehicle_speed=10.0,
                               vehicle_mass=50_000.0)
        kin = chain_geometry(st.q, m.pontoon_length)
        a = WaveDetector(0.05, 0.15, 30.0).update(m, st.q, st.stop_side, st.vehicle_x, True,
                                                  kin, t_s=0.0, speed_m_s=10.0)
        out = SimpleNamespace(q=st.q, kin=kin, vehicle_x_m=st.vehicle_x, has_vehicle=True,
                              assessment=a, markers=True)
        frame = live_frame(m, out, 1_000_000_000)
        fx = FoxgloveLive(m, frame_id='bridge', name='bench', port=0)
        with tempfile.TemporaryDirectory() as d:
            rv = RerunLive(m, None, sink=rr.FileSink(str(Path(d) / 'b.rrd')))
            t = [1_000_000_000]

            def rerun_frame():
                t[0] += 100_000_000
                rv.scene(SimpleNamespace(**{**frame.__dict__, 't_ns': t[0]}), 0)
            times = {'live_frame': _best_ms(lambda: live_frame(m, out, 1)),
                     'foxglove scene_update': _best_ms(lambda: fx.scene_update(frame, 0)),
                     'foxglove encode': _best_ms(lambda: fx.scene_update(frame, 0).encode()),
                     'rerun scene (mean over batches)': _mean_ms(rerun_frame)}
            rv.close()
        fx.close()
        print(f'N = {n}: ' + ', '.join(f'{k} {v:.3f} ms' for k, v in times.items()))


if __name__ == '__main__':
    main()
