"""First run of the reference scenarios with hydro.model: bem (issue 12), as JSON on stdout.

For the 50 t reference scenario (msg_config/reference_50t.yaml) with ``hydro.model: bem``
and the given database: the accumulation at node 6 and the bridge's largest at 3, 6, 9,
10 and 15 m/s, with the scenario's viscous damping ratios kept (``viscous``) and set to 0
(``potential``: radiation damping alone); the same five runs of the coefficient model
beside them; and the linear analysis (docs/physics.md section 7) with the BEM mass: with
A_inf (``analysis.linear``), and frequency-consistent, each free-hinge mode iterated to
``omega = omega(A(omega))`` with A interpolated in the database (A_inf above its range).

Usage: python scripts/bem_first_run.py DB.npz [--speeds 3,6,9,10,15] [--quick]
"""

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from floating_bridge_twin.analysis.linear import LinearModel, analyse, linearise, modes
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.cummins import dof_jacobian
from floating_bridge_twin.core.dynamics import mass_matrix
from floating_bridge_twin.core.hydro_db import load_database
from floating_bridge_twin.core.kinematics import kinematics
from floating_bridge_twin.core.model import BridgeModel

ROOT = Path(__file__).resolve().parents[1]


def frequency_consistent(model, db, iters: int = 30):
    """Least phase speed (m/s) over the free-hinge modes with A(omega) at each mode's omega."""
    lin = linearise(model)
    q0 = lin.q_eq
    G, _ = dof_jacobian(model, kinematics(q0, np.zeros_like(q0), model.pontoon_length))
    M0 = mass_matrix(model, q0, added=False)

    def A_at(w):
        if w >= db.omega[-1]:
            return db.added_mass_inf
        if w <= db.omega[0]:
            return db.added_mass[0]
        k = int(np.searchsorted(db.omega, w))
        f = (w - db.omega[k - 1]) / (db.omega[k] - db.omega[k - 1])
        return (1 - f) * db.added_mass[k - 1] + f * db.added_mass[k]

    base = modes(lin, None, model.pontoon_length, model.pontoons)
    out = []
    for j in range(base.omega_rad_s.size):
        w = base.omega_rad_s[j]
        for _ in range(iters):
            Mw = M0 + G.T @ A_at(w) @ G
            res = modes(LinearModel(q0, Mw, lin.C, lin.K, lin.Phi), None, model.pontoon_length,
                        model.pontoons)
            w_new = res.omega_rad_s[j]
            if abs(w_new - w) < 1e-6 * w:
                w = w_new
                break
            w = 0.5 * (w + w_new)
        kappa = res.wave_numbers_rad_m[j]
        out.append((w, kappa, w / kappa if kappa > 0 else math.inf))
    speeds = [c for *_, c in out if math.isfinite(c)]
    return {'wave_speed_m_s': min(speeds),
            'modes': [{'omega_rad_s': w, 'kappa_rad_m': k, 'phase_speed_m_s': c}
                      for w, k, c in out[:8]]}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('database')
    ap.add_argument('--speeds', default='3,6,9,10,15')
    ap.add_argument('--quick', action='store_true', help='dt = 4 ms (prediction step)')
    a = ap.parse_args(argv)
    dbp = str(Path(a.database).resolve())
    coef = BridgeModel.from_yaml(ROOT / 'msg_config' / 'reference_50t_coefficients.yaml')
    if a.quick:
        coef = coef.replace(dt=4e-3)
    variants = {
        'coefficients': coef,
        'bem_viscous': coef.replace(hydro_model='bem', hydro_database=dbp),
        'bem_potential': coef.replace(hydro_model='bem', hydro_database=dbp,
                                      heave_damping_ratio=0.0, pitch_damping_ratio=0.0),
    }
    report = {'database': Path(dbp).name, 'dt_s': coef.dt, 'runs': {}}
    for name, model in variants.items():
        rows = []
        for v in (float(x) for x in a.speeds.split(',')):
            t0 = time.perf_counter()
            res = simulate(model, speed_m_s=v, keep_history=False)
            rows.append({'speed_m_s': v, 'node6_m': res.summary['nodes'][6]['accumulation_m'],
                         'max_m': res.summary['max_accumulation_m'],
                         'max_node': res.summary['max_accumulation_node'],
                         'wall_s': round(time.perf_counter() - t0, 1)})
            print(name, rows[-1], file=sys.stderr, flush=True)
        report['runs'][name] = rows
    bem = variants['bem_viscous']
    report['linear_coefficients_wave_speed_m_s'] = analyse(coef)['wave_speed_m_s']
    report['linear_bem_A_inf_wave_speed_m_s'] = analyse(bem)['wave_speed_m_s']
    report['linear_bem_A_omega'] = frequency_consistent(bem, load_database(dbp))
    print(json.dumps(report, indent=1))


if __name__ == '__main__':
    main()
