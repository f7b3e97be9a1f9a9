"""Cost of the prediction and the speed advice against the twin node's real-time budget.

The reference bridge (15 pontoons), a 50 t moving mass at 15 m/s, 15 m onto the
bridge (a hill ahead). Measured within this one run:

- the core step (model dt 1 ms) and a prediction step (dt 4 ms, the node's
  ADVICE_DT_S, including the uplift measurement after each step);
- one 3 s prediction (ADVICE_HORIZON_S) and one full advice (all its predictions):
  on the bridge with the hill already above the threshold (top and floor: 2
  predictions) and 5 m before the bridge (a full bisection);
- what that means for the node at 100 Hz: the share of a tick the core needs
  (10 steps), and the latency of one advice when it gets ADVICE_BUDGET_FRACTION
  of every period;
- the ensemble advice (issue 15, item 3) against the bisection it replaced
  (``prediction._bisect_gen``, one Python prediction at a time), same states, same run,
  CPU time of this process (the wall time in brackets: on a loaded machine it includes
  waiting): entering (accumulation rule), and three class-based cases with the static
  table (entering, on the bridge at 12 and 18 m/s).

Usage: python benchmarks/bench_predict.py [--repeat K]
"""

import argparse
import platform
import time

import numpy as np

from floating_bridge_twin.runtime import twin as runtime_twin
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.analysis.prediction import advise, predict, run_to_end
from floating_bridge_twin.analysis.simulate import simulate

REF = 'msg_config/reference_50t_coefficients.yaml'


def best(fn, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = fn()
        out.append(time.perf_counter() - t0)
    return min(out), r


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--repeat', type=int, default=5)
    a = ap.parse_args()
    print(f'machine: {platform.machine()} {platform.processor() or ""} '
          f'python {platform.python_version()} numpy {np.__version__}')
    m = BridgeModel.from_yaml(REF)
    st = simulate(m, speed_m_s=15.0, duration_s=1.0, keep_history=False).final_state
    hz, dt_p, hor = 100.0, runtime_twin.ADVICE_DT_S, runtime_twin.ADVICE_HORIZON_S
    frac = runtime_twin.ADVICE_BUDGET_FRACTION

    def core_steps():
        s = st.copy()
        for _ in range(2000):
            step(m, s)
    t_core, _ = best(core_steps, a.repeat)
    us_core = t_core / 2000 * 1e6
    t_pred, p = best(lambda: predict(m, st, horizon_s=hor, dt_s=dt_p), a.repeat)
    us_pstep = t_pred / p.steps * 1e6
    t_adv, adv = best(lambda: advise(m, st, threshold_m=0.05, floor_m_s=1.0, horizon_s=hor,
                                     dt_s=dt_p), max(a.repeat // 2, 1))
    from floating_bridge_twin.core.state import equilibrium_state
    st_in = equilibrium_state(m, vehicle_x=-5.0, vehicle_speed=15.0)
    t_bis, adv_b = best(lambda: advise(m, st_in, threshold_m=0.055, floor_m_s=3.0,
                                       horizon_s=hor, dt_s=dt_p), max(a.repeat // 2, 1))
    period = 1.0 / hz
    per_tick_core = 10 * us_core * 1e-6           # 1 ms steps per 10 ms tick
    latency = t_adv / (frac * period) * period
    rows = [
        ('core step (dt 1 ms)', f'{us_core:.1f} us', f'{1e-3 / (us_core * 1e-6):.0f}x real time'),
        (f'prediction step (dt {dt_p * 1e3:g} ms, with measurement)', f'{us_pstep:.1f} us',
         f'{us_pstep / us_core:.1f}x a core step'),
        (f'one prediction ({hor:g} s horizon, {p.steps} steps)', f'{t_pred * 1e3:.1f} ms',
         f'{hor / t_pred:.0f}x faster than real time'),
        (f'one advice ({adv.evaluations} predictions)', f'{t_adv * 1e3:.1f} ms',
         f'{t_adv / t_pred:.1f}x one prediction'),
        (f'one advice, full search ({adv_b.evaluations} predictions, entering)',
         f'{t_bis * 1e3:.1f} ms', f'latency {t_bis / frac:.2f} s at {frac * 100:g} % of each period'),
        ('core share of a 100 Hz tick', f'{per_tick_core * 1e3:.2f} ms',
         f'{per_tick_core / period * 100:.1f} % of the period'),
        (f'advice latency at {frac * 100:g} % of each 100 Hz period', f'{latency:.2f} s',
         f'{latency / hor:.2f} of the horizon'),
    ]
    w = max(len(r[0]) for r in rows)
    for r in rows:
        print(f'{r[0]:<{w}}  {r[1]:>10}  {r[2]}')
    print(f'advice: {adv.advised_speed_m_s:.2f} m/s (current 15), predicted '
          f'{adv.predicted_at_current_m:.3f} m at 15 m/s, feasible {adv.feasible}')
    ensemble_vs_bisection(m, a.repeat)


def ensemble_vs_bisection(m, repeat):
    """The ensemble advice against the old bisection, same run (module doc)."""
    import os
    from floating_bridge_twin.analysis import prediction as P
    from floating_bridge_twin.core.state import equilibrium_state
    tbl = P.table_for(m, m.vehicle_mass)
    lim = m.crossing_limits                     # the scenario's class thresholds
    cases = [('entering, accumulation', -5.0, 15.0, 3.0, None, None),
             ('entering, classes', -5.0, 15.0, 1.0, tbl, lim),
             ('on at 20 m, 12 m/s, classes', 20.0, 12.0, 1.0, tbl, lim),
             ('on at 40 m, 18 m/s, classes', 40.0, 18.0, 1.0, tbl, lim)]
    print(f'\nensemble advice (ADVICE_MEMBERS = {P.ADVICE_MEMBERS}) vs bisection, load '
          f'average {os.getloadavg()[0]:.2f}; CPU ms (wall ms)')
    print(f'{"case":<30} {"bisection":>18} {"ensemble":>18} {"ratio":>6}  advised (bis / ens), '
          f'predictions, member-steps')
    for name, x, v, floor, table, lim in cases:
        st = equilibrium_state(m, vehicle_x=x, vehicle_speed=v)
        args = P._advice_args(m, st, 0.055, floor, None, 3.0, 30.0, 0.004, 0.25, 0.002,
                              table, lim)
        out = {}
        for label, fn in (('bis', P._bisect_gen), ('ens', P._advise_gen)):
            cpu, wall = [], []
            for _ in range(max(repeat // 2, 1)):
                t0, c0 = time.perf_counter(), time.process_time()
                res = run_to_end(fn(*args))
                cpu.append(time.process_time() - c0)
                wall.append(time.perf_counter() - t0)
            out[label] = (min(cpu), min(wall), res)
        (cb, wb, rb), (ce, we, re_) = out['bis'], out['ens']
        print(f'{name:<30} {cb * 1e3:8.1f} ({wb * 1e3:6.1f}) {ce * 1e3:8.1f} ({we * 1e3:6.1f}) '
              f'{cb / ce:6.1f}  {rb.advised_speed_m_s:.3f} / {re_.advised_speed_m_s:.3f}, '
              f'{rb.evaluations} / {re_.evaluations}, {rb.steps} / {re_.steps}')


if __name__ == '__main__':
    main()
