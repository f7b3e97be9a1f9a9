"""Fixed-step Moreau-Jean integration: energy, convergence order, hinge stops.

References: the exact energy (floating_bridge_twin.analysis.energy), scipy's DOP853 at
rtol 1e-11 on the smooth ODE ``ddq = Mq^-1 (Q - C)``, and the stop bounds.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import cho_factor, cho_solve

from floating_bridge_twin.core.dynamics import assemble
from floating_bridge_twin.analysis.energy import energy
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.kinematics import kinematics
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.state import State, equilibrium_state


def _free_model(**kw):
    base = dict(pontoons=4, buoyancy='linear', heave_damping_ratio=0.0, pitch_damping_ratio=0.0,
                hinge_play=None, vehicle_mass=0.0)
    base.update(kw)
    return BridgeModel(**base)


def _perturbed(model, amp=1.0):
    s = equilibrium_state(model, vehicle_x=-100.0, vehicle_speed=0.0, vehicle_mass=0.0)
    rng = np.random.default_rng(3)
    s.q[0] += 0.15 * amp
    s.q[1:] += amp * rng.uniform(-0.05, 0.05, model.pontoons)
    s.dq[:] = amp * rng.uniform(-0.1, 0.1, model.n_coordinates)
    return s


def _e_eq(model):
    e = equilibrium_state(model)
    return energy(model, e.q, e.dq)['total']


def _rhs(model):
    def f(t, y):
        n = model.n_coordinates
        q, dq = y[:n], y[n:]
        kin = kinematics(q, dq, model.pontoon_length)
        a = assemble(model, kin, None)
        return np.concatenate([dq, cho_solve(cho_factor(a.Mq), a.rhs)])
    return f


def _run(model, s, T, dt):
    s = s.copy()
    for _ in range(int(round(T / dt))):
        step(model, s, dt)
    return s


def test_energy_conserved_to_first_order():
    """No damping, no stops, linear buoyancy: the energy error is bounded and O(dt)
    (it halves with dt), with no drift over 20 natural periods."""
    m = _free_model()
    s0 = _perturbed(m)
    E0 = energy(m, s0.q, s0.dq)['total']
    scale = E0 - _e_eq(m)          # energy of the oscillation (J)
    errs = []
    for dt in (2e-3, 1e-3):
        s = s0.copy()
        worst = 0.0
        for i in range(int(20.0 / dt)):
            step(m, s, dt)
            if i % 10 == 0:
                worst = max(worst, abs(energy(m, s.q, s.dq)['total'] - E0))
        errs.append(worst / scale)
        end_err = abs(energy(m, s.q, s.dq)['total'] - E0) / scale
        assert end_err <= 1.5 * worst + 1e-12          # no secular drift
    assert errs[1] < 0.05
    assert 1.6 < errs[0] / errs[1] < 2.6, errs


def test_converges_to_dop853_with_order_one():
    """As dt halves the end-state error against DOP853 (rtol 1e-11) halves: order 1."""
    m = _free_model()
    s0 = _perturbed(m)
    T = 2.0
    n = m.n_coordinates
    ref = solve_ivp(_rhs(m), (0.0, T), np.concatenate([s0.q, s0.dq]), method='DOP853',
                    rtol=1e-11, atol=1e-12).y[:n, -1]
    errs = []
    for dt in (4e-3, 2e-3, 1e-3, 5e-4):
        errs.append(np.max(np.abs(_run(m, s0, T, dt).q - ref)))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 0.85) & (orders < 1.2)), (errs, orders)
    assert errs[-1] < 2e-3


@pytest.mark.parametrize('buoyancy', ['linear', 'nonlinear'])
def test_stops_bound_angles_and_never_add_energy(buoyancy):
    """With play 0.5 deg and large initial motion, |a_k| <= alpha0 + 1e-12 always and the
    energy (no damping) never rises above its start by more than the O(dt) scheme error
    of the free motion (1 % of the oscillation energy), nor on average at the end."""
    m = _free_model(buoyancy=buoyancy, hinge_play=np.deg2rad(0.5))
    s = _perturbed(m, amp=0.3)
    s.q[2:] = np.clip(s.q[2:], -m.hinge_play, m.hinge_play)
    E0 = energy(m, s.q, s.dq)['total']
    scale = E0 - _e_eq(m)
    locked_any = False
    Es = []
    for i in range(4000):
        step(m, s, 1e-3)
        assert np.max(np.abs(s.q[2:])) <= m.hinge_play + 1e-12
        locked_any |= bool(np.any(s.stop_side))
        Es.append(energy(m, s.q, s.dq)['total'])
    assert locked_any
    assert max(Es) <= E0 + 0.01 * scale
    assert np.mean(Es[-1000:]) <= E0 + 0.002 * scale


def test_hinges_lock_under_vehicle_and_release_after():
    """A 50 t vehicle at 3 m/s: hinges near it close their play (held at stops) and
    open again after it has left; |a| <= alpha0 throughout (docs/physics.md section 5)."""
    m = BridgeModel(pontoons=8, vehicle_mass=50000.0, vehicle_speed=3.0)
    s = equilibrium_state(m)
    locked_near = 0
    while s.vehicle_x < m.bridge_length + 15.0:
        step(m, s, 2e-3)
        assert np.max(np.abs(s.q[2:])) <= m.hinge_play + 1e-12
        if 0.0 < s.vehicle_x < m.bridge_length:
            j = int(s.vehicle_x // m.pontoon_length)     # pontoon under the vehicle
            near = s.stop_side[max(j - 2, 0):j + 2]
            locked_near += int(np.any(near))
    assert locked_near > 0.5 * (m.bridge_length / 3.0) / 2e-3
    for _ in range(5000):
        step(m, s, 2e-3)
    assert not np.any(s.stop_side)


def test_moving_force_and_moving_mass_agree_at_low_speed():
    """At 0.5 m/s (footprint 6 m entering from the shore) the vehicle's inertia hardly
    matters: both vehicle models give the same node history to within 5 mm, and differ
    more at 15 m/s."""
    m = BridgeModel(pontoons=6, vehicle_mass=30000.0, dt=2e-3, vehicle_footprint=6.0,
                    left_end={'stiffness': 1e7, 'damping': 2e5})
    diffs = []
    for v in (0.5, 15.0):
        a = simulate(m.replace(vehicle_model='moving_mass'), speed_m_s=v, duration_s=8.0,
                     start_x_m=-3.0)
        b = simulate(m.replace(vehicle_model='moving_force'), speed_m_s=v, duration_s=8.0,
                     start_x_m=-3.0)
        diffs.append(np.max(np.abs(a.disp - b.disp)))
    assert diffs[0] < 5e-3
    assert diffs[1] > diffs[0]
