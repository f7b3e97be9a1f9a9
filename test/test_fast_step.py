"""The O(N) fast engine against the dense reference (dynamics.assemble + Cholesky + hinges).

The reference stays the independent check: it builds Mq by the homogeneous matrix
method and Q - C from Legnani's 4x4 matrices; the fast engine never forms Mq and
computes everything with 3-vectors (spatial forces, articulated-body sweeps).

Tolerances. Forces are sums of the same terms: 1e-12 of their scale. Mq^-1 b: both
solvers are backward stable, so each is checked by its residual in the reference
Mq (1e-13 of ||Mq|| ||x||), and the two solutions differ by at most a small multiple
of cond(Mq) eps (cond(Mq) ~ 1e6 at N = 15, 2e8 at N = 60, from the chain's long
lever arms). Trajectories over thousands of steps: q, dq and the stop impulses to
1e-9 of their size for N <= 15; at N = 60 each engine's Mq^-1 carries round-off
of cond(Mq) eps ~ 4e-8 per step (the reference's own error against an
extended-precision solve is of that size), so there q agrees to 5e-8 and dq and
impulses to 1e-7 (measured: q ~ 7e-9, dq ~ 1e-8). The stop sides must be identical
at every step.
"""

import numpy as np
import pytest

from floating_bridge_twin.core.engines import fast_qp, fast_sweep
from floating_bridge_twin.core.engines import fast as fs, warm
from floating_bridge_twin.core import engines as integrator
from floating_bridge_twin.core.dynamics import VehicleLoad, assemble
from floating_bridge_twin.core.errors import ConfigError, InputError, NumericalError
from floating_bridge_twin.core.hinges import project_velocity as ref_project
from floating_bridge_twin.core.hydro import immersion_profile
from floating_bridge_twin.core.kinematics import kinematics
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state
from scipy.linalg import cho_factor

EPS = np.finfo(float).eps


@pytest.fixture(scope='module', autouse=True)
def _compiled():
    warm.warm_up()


VARIANTS = [
    dict(),
    dict(buoyancy='linear'),
    dict(vehicle_model='moving_force'),
    dict(vehicle_footprint=9.0),
    dict(vehicle_footprint=9.0, vehicle_model='moving_force'),
    dict(left_end='pinned', right_end={'stiffness': 1.0e6, 'damping': 1.0e4}),
    dict(hinge_play=None),
]


def _random_state(model, rng, amp=0.05):
    n = model.n_coordinates
    q = equilibrium_state(model).q + amp * rng.standard_normal(n)
    dq = 0.3 * rng.standard_normal(n)
    return q, dq


@pytest.mark.parametrize('N', [1, 2, 15, 60])
@pytest.mark.parametrize('kw', VARIANTS, ids=lambda kw: ','.join(f'{k}={v}' for k, v in kw.items()) or 'default')
def test_rhs_and_mass_solve_match_reference(N, kw):
    """Q - C (every load of dynamics.assemble, incl. the footprint's kink and landing forces)
    is the same by O(N) spatial forces as by the homogeneous matrix method, and the
    articulated-body recursion solves the reference's dense Mq (residual at round-off,
    and the same solution within cond(Mq) eps) for random states, partly dry / awash."""
    rng = np.random.default_rng(N * 100 + len(kw))
    m = BridgeModel(pontoons=N, **kw)
    for x_v, v, a in ((0.37 * m.bridge_length, 7.0, 0.5), (-1.0, 9.0, 0.0),
                      (m.pontoon_length * min(N - 1, 1), 4.0, -1.0), (m.bridge_length + 3.0, 3.0, 0.0)):
        q, dq = _random_state(m, rng, amp=0.2 if N <= 2 else 0.05)
        veh = VehicleLoad(x_v, v, a, 50000.0)
        asm = assemble(m, kinematics(q, dq, m.pontoon_length), veh)
        r = fs.rhs(m, q, dq, veh)
        assert np.max(np.abs(r - asm.rhs)) <= 1e-12 * np.max(np.abs(asm.rhs))
        b = rng.standard_normal(N + 1) * np.max(np.abs(asm.rhs))
        x = fs.solve_mass(m, q, b, veh)
        res = np.linalg.norm(asm.Mq @ x - b) / (np.linalg.norm(asm.Mq, 2) * np.linalg.norm(x))
        assert res < 1e-13
        ref = np.linalg.solve(asm.Mq, b)
        bound = 20.0 * np.linalg.cond(asm.Mq) * EPS
        assert np.linalg.norm(x - ref) <= bound * np.linalg.norm(ref)
        acc = fs.accelerations(m, q, dq, veh)
        ref_acc = np.linalg.solve(asm.Mq, asm.rhs)
        assert np.linalg.norm(acc - ref_acc) <= bound * np.linalg.norm(ref_acc)


@pytest.mark.parametrize('N', [2, 15, 60])
def test_hybrid_sweep_is_the_kkt_solution(N):
    """With hinges A held at prescribed velocity changes, the hybrid-dynamics sweep gives
    the solution of the dense KKT system [Mq -E^T; E 0] (d, lam) = (0, d_A): the O(N)
    recursion is the exact constrained solve the QP needs."""
    rng = np.random.default_rng(7 + N)
    m = BridgeModel(pontoons=N)
    q, _ = _random_state(m, rng)
    veh = VehicleLoad(0.5 * m.bridge_length, 5.0, 0.0, 80000.0)
    asm = assemble(m, kinematics(q, np.zeros_like(q), m.pontoon_length), veh)
    Ilink, S, _ = fs._assemble(m, q, np.zeros_like(q), veh)
    n = N + 1
    A = np.flatnonzero(rng.random(N - 1) < 0.5) + 2
    presc = np.zeros(n, dtype=np.bool_)
    presc[A] = True
    val = np.zeros(n)
    val[A] = rng.standard_normal(A.size)
    x, lam = np.empty(n), np.empty(n)
    ok = fast_sweep.sweep(Ilink, S, np.zeros(n), presc, val, x, lam, np.empty((n, 6)),
                  np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n))
    assert ok
    E = np.eye(n)[A]
    K = np.block([[asm.Mq, -E.T], [E, np.zeros((A.size, A.size))]])
    sol = np.linalg.solve(K, np.concatenate([np.zeros(n), val[A]]))
    scale = np.linalg.cond(asm.Mq) * EPS * 50
    assert np.allclose(x, sol[:n], rtol=0, atol=scale * np.max(np.abs(sol[:n])))
    if A.size:
        assert np.allclose(lam[A], sol[n:], rtol=0, atol=scale * np.max(np.abs(sol[n:])))
    free = np.setdiff1d(np.arange(n), A)
    assert np.all(lam[free] == 0.0)


def test_partial_backward_restart_is_the_full_sweep():
    """The primal method's sweeps restart their backward pass above the one hinge whose
    side changed (fast_qp._hybrid with ``changed``); over 40 random one-hinge
    changes on a 60-pontoon chain the restarted sweep gives bit for bit the velocity
    changes and impulses of a full sweep on fresh arrays."""
    rng = np.random.default_rng(7)
    m = BridgeModel(pontoons=60, hinge_play=0.01)
    q, _ = _random_state(m, rng)
    Ilink, S, _ = fs._assemble(m, q, np.zeros_like(q), None)
    n, h = S.shape[0], S.shape[0] - 2
    lo, hi = -1.0 - rng.random(h), 1.0 + rng.random(h)
    side = rng.integers(-1, 2, h).astype(np.int8)

    def arrays():
        return (np.zeros(n), np.zeros(n, dtype=np.bool_), np.zeros(n), np.empty(n),
                np.empty(n), np.empty((n, 6)), np.empty((n, 3)), np.empty((n, 3)),
                np.empty(n), np.empty(n))

    kept = arrays()
    assert fast_qp._hybrid(Ilink, S, side, lo, hi, *kept)
    for _ in range(40):
        k = int(rng.integers(h))
        side[k] = (side[k] + 2) % 3 - 1          # -1 -> 0 -> 1 -> -1
        assert fast_qp._hybrid(Ilink, S, side, lo, hi, *kept, k)
        fresh = arrays()
        assert fast_qp._hybrid(Ilink, S, side, lo, hi, *fresh)
        assert np.array_equal(kept[3], fresh[3]) and np.array_equal(kept[4], fresh[4])


def test_projection_all_hinges_at_stops_n100():
    """The stress case of bench_scaling.py ('all': a zigzag with every hinge pushed into
    its stop, where PDAS thrashes, stops early, and the primal method with restarted
    sweeps solves the QP) gives the dense reference's sides and impulses."""
    m = BridgeModel(pontoons=100)
    s = equilibrium_state(m, vehicle_x=0.45 * m.bridge_length, vehicle_speed=10.0)
    sign = np.where(np.arange(99) % 2 == 0, 1.0, -1.0)
    s.q[2:] = m.hinge_play * sign
    s.dq[2:] = 0.5 * sign
    veh = VehicleLoad(s.vehicle_x, 0.0, 0.0, s.vehicle_mass)
    asm = assemble(m, kinematics(s.q, s.dq, m.pontoon_length), veh)
    v_free = s.dq + np.linalg.solve(asm.Mq, m.dt * asm.rhs)
    v_ref, side_ref, imp_ref = ref_project(cho_factor(asm.Mq), v_free, s.q[2:], m.hinge_play,
                                           m.dt, warm=sign.astype(np.int8))
    sw0 = fs.QP_SWEEPS.copy()
    v, side, imp = fs.project_velocity(m, s.q, v_free, vehicle=veh, warm=sign.astype(np.int8))
    assert fs.QP_SWEEPS[1] > sw0[1]                 # the primal method did run
    assert np.count_nonzero(side_ref) >= 90
    assert np.array_equal(side, side_ref)
    assert np.max(np.abs(imp - imp_ref)) <= 1e-7 * np.max(np.abs(imp_ref))
    assert np.max(np.abs(v - v_ref)) <= 1e-7 * np.max(np.abs(v_ref))


def _stopped_state(N, play, steps):
    """A 135 t load parked mid-bridge on small free play: many hinges at their stops."""
    m = BridgeModel(pontoons=N, vehicle_mass=135000.0, hinge_play=play, engine='reference')
    s = equilibrium_state(m, vehicle_x=0.45 * m.bridge_length, vehicle_speed=0.0)
    for _ in range(steps):
        integrator.step(m, s)
    return m, s


@pytest.mark.parametrize('N', [15, 60])
def test_projection_same_impulses_many_stops(N):
    """On a step where many hinges are at their stops at once, the O(N) projection (PDAS
    warm-started, and the primal fallback alone) gives the reference's stop sides,
    impulses and velocities (the QP solution is unique: Mq is positive definite)."""
    m, s = _stopped_state(N, 0.002, 400)
    kin = kinematics(s.q, s.dq, m.pontoon_length)
    veh = VehicleLoad(s.vehicle_x, 0.0, 0.0, s.vehicle_mass)
    asm = assemble(m, kin, veh)
    cho = cho_factor(asm.Mq)
    v_free = s.dq + np.linalg.solve(asm.Mq, m.dt * asm.rhs)
    v_ref, side_ref, imp_ref = ref_project(cho, v_free, s.q[2:], m.hinge_play, m.dt,
                                           warm=s.stop_side)
    assert np.count_nonzero(side_ref) >= 8
    for rounds, warm in ((12, s.stop_side), (12, None), (0, None)):
        v, side, imp = fs.project_velocity(m, s.q, v_free, vehicle=veh, warm=warm,
                                           pdas_rounds=rounds)
        assert np.array_equal(side, side_ref)
        tol = 1e-9 if N <= 15 else 1e-7
        assert np.max(np.abs(imp - imp_ref)) <= tol * np.max(np.abs(imp_ref))
        assert np.max(np.abs(v - v_ref)) <= tol * np.max(np.abs(v_ref))


def _compare(model_kw, N, steps, state_kw=None, init=None, accel=0.0):
    m_ref = BridgeModel(pontoons=N, engine='reference', **model_kw)
    m_fast = m_ref.replace(engine='fast')
    s_ref = equilibrium_state(m_ref, **(state_kw or {}))
    if init is not None:
        init(m_ref, s_ref)
    s_ref.vehicle_accel = accel
    s_fast = s_ref.copy()
    q_eq = s_ref.q.copy()
    dqe = qe = de = ie = 0.0
    qs = vs = isz = 0.0
    max_stops = 0
    dry = awash = False
    for _ in range(steps):
        integrator.step(m_ref, s_ref)
        integrator.step(m_fast, s_fast)
        assert np.array_equal(s_ref.stop_side, s_fast.stop_side)
        qe = max(qe, np.max(np.abs(s_ref.q - s_fast.q)))
        de = max(de, np.max(np.abs(s_ref.dq - s_fast.dq)))
        ie = max(ie, np.max(np.abs(s_ref.stop_impulse - s_fast.stop_impulse), initial=0.0))
        qs = max(qs, np.max(np.abs(s_ref.q - q_eq)))
        vs = max(vs, np.max(np.abs(s_ref.dq)))
        isz = max(isz, np.max(np.abs(s_ref.stop_impulse), initial=0.0))
        max_stops = max(max_stops, int(np.count_nonzero(s_ref.stop_side)))
        kin = kinematics(s_ref.q, s_ref.dq, m_ref.pontoon_length)
        e0, e1 = immersion_profile(kin, m_ref.hinge_height)
        d_lo = np.minimum(e0, e0 + e1 * m_ref.pontoon_length)
        d_hi = np.maximum(e0, e0 + e1 * m_ref.pontoon_length)
        dry |= bool(np.any(d_hi <= 0.0))
        awash |= bool(np.any(d_lo >= m_ref.pontoon_depth))
    for a, b in ((s_ref.vehicle_x, s_fast.vehicle_x), (s_ref.t, s_fast.t),
                 (s_ref.steps, s_fast.steps), (s_ref.vehicle_speed, s_fast.vehicle_speed)):
        assert a == b
    tol = 1e-9 if N <= 15 else 1e-7
    assert qe <= (1e-9 if N <= 15 else 5e-8) * qs, (qe, qs)
    assert de <= tol * vs, (de, vs)
    assert ie <= tol * max(isz, 1e-300), (ie, isz)
    return dict(max_stops=max_stops, dry=dry, awash=awash, impulse=isz)


CASES = [
    # (id, model keywords, state keywords, steps)
    ('point-mass-landing-kinks', dict(vehicle_speed=10.0), dict(vehicle_x=-0.3), 2500),
    ('point-force', dict(vehicle_speed=10.0, vehicle_model='moving_force'), dict(vehicle_x=-0.3), 2000),
    ('footprint-mass-landing', dict(vehicle_speed=9.0, vehicle_footprint=9.0), dict(vehicle_x=-4.0), 2500),
    ('footprint-force', dict(vehicle_speed=9.0, vehicle_footprint=9.0, vehicle_model='moving_force'),
     dict(vehicle_x=-4.0), 1500),
    ('linear-pinned-spring', dict(vehicle_speed=6.0, buoyancy='linear', left_end='pinned',
                                  right_end={'stiffness': 2.0e6, 'damping': 3.0e4}),
     dict(vehicle_x=1.0), 2000),
    ('heavy-small-play', dict(vehicle_speed=1.87, vehicle_mass=135000.0, hinge_play=0.002),
     dict(vehicle_x=-0.1), 3000),
]


@pytest.mark.parametrize('name,model_kw,state_kw,steps', CASES, ids=[c[0] for c in CASES])
def test_trajectories_match_reference_n15(name, model_kw, state_kw, steps):
    """Thousands of steps of the reference case (N = 15) through landing, kinks and
    stops: the fast engine follows the reference trajectory to 1e-9 with identical
    stop sides at every step, for point/footprint and moving mass/force vehicles."""
    out = _compare(model_kw, 15, steps, state_kw)
    assert out['max_stops'] >= 1
    if name == 'heavy-small-play':
        assert out['max_stops'] >= 10


def _lift(m, s):
    s.q[0] += 0.5
    s.q[1] = 0.03 if m.pontoons > 2 else 0.3


@pytest.mark.parametrize('N,buoy', [(1, 'nonlinear'), (2, 'nonlinear'), (15, 'nonlinear'),
                                    (15, 'linear')])
def test_trajectories_partly_out_of_water(N, buoy):
    """Released from a tilted, lifted pose (one end out of the water, the other submerged
    to the deck), with a braking vehicle: exact piecewise buoyancy (and the linear
    option) give the same trajectory in both engines."""
    kw = dict(buoyancy=buoy, vehicle_speed=8.0)
    out = _compare(kw, N, 1500, dict(vehicle_x=0.2 * N * 6.7), init=_lift, accel=-2.0)
    if buoy == 'nonlinear':
        assert out['dry'] and out['awash']


def test_trajectory_backwards_vehicle_and_many_stops_n60():
    """N = 60 with a heavy load moving right-to-left (kink impulses with v < 0) and many
    hinges at their stops: same trajectory within the conditioning bound."""
    def back(m, s):
        s.vehicle_x = m.bridge_length - 0.2
        s.vehicle_speed = -8.0
    out = _compare(dict(vehicle_mass=135000.0, hinge_play=0.003), 60, 1500, init=back)
    assert out['max_stops'] >= 10


def test_trajectory_n60_footprint_pinned():
    """N = 60, footprint moving mass over pinned ends, nonlinear buoyancy: the O(N) step
    agrees with the dense reference."""
    _compare(dict(vehicle_speed=10.0, vehicle_footprint=12.0, left_end='pinned',
                  right_end='pinned'), 60, 800, dict(vehicle_x=-5.0))


def test_engine_key_validated_and_round_trips():
    """solver.engine is a validated choice with 'fast' the default and survives to_dict."""
    assert BridgeModel().engine == 'fast'
    m = BridgeModel.from_dict({'solver': {'engine': 'reference'}})
    assert m.engine == 'reference'
    assert BridgeModel.from_dict(m.to_dict()) == m
    with pytest.raises(ConfigError, match='solver.engine'):
        BridgeModel(engine='turbo')


def test_errors_leave_state_untouched():
    """A non-finite state raises NumericalError and leaves the state as it was; wrongly
    shaped state arrays are refused (the compiled kernel does no bounds checks)."""
    m = BridgeModel(pontoons=5)
    s = equilibrium_state(m)
    s.q[3] = np.nan
    before = s.copy()
    with pytest.raises(NumericalError):
        fs.step(m, s)
    assert s.steps == 0 and s.t == before.t
    assert np.array_equal(s.q, before.q, equal_nan=True)
    s2 = equilibrium_state(m)
    s2.stop_side = np.zeros(2, np.int8)
    with pytest.raises(InputError, match='stop_side'):
        fs.step(m, s2)
    with pytest.raises(InputError, match='b must have shape'):
        fs.solve_mass(m, s2.q, np.ones(3))


@pytest.mark.parametrize('N', [1, 2, 15, 60])
def test_inverse_mass_diagonal(N):
    """The O(N) propagator recursion for diag(Mq^-1) (the weights of the QP's multiplier
    test, as the reference's diag(P)) equals the diagonal of the dense inverse."""
    rng = np.random.default_rng(11 + N)
    m = BridgeModel(pontoons=N)
    q, _ = _random_state(m, rng)
    veh = VehicleLoad(0.4 * m.bridge_length, 5.0, 0.0, 50000.0)
    Mq = assemble(m, kinematics(q, np.zeros_like(q), m.pontoon_length), veh).Mq
    ref = np.diag(np.linalg.inv(Mq))
    got = fs.inverse_mass_diagonal(m, q, veh)
    assert np.all(np.abs(got - ref) <= 20.0 * np.linalg.cond(Mq) * EPS * ref)


def test_random_models_and_states_same_step():
    """80 seeded random models and states (depths, heights, play 0 / small / none, both
    buoyancy and damping options, vehicle models, footprints, end supports, vehicle at a
    node, at an end, reversing, parked, braking, several dt; warm stop sides at random):
    three steps of the fast engine equal the reference's (stop sides identical)."""
    rng = np.random.default_rng(42)
    for _ in range(80):
        N = int(rng.choice([1, 2, 3, 7, 15, 30]))
        D = float(rng.uniform(0.8, 2.0))
        m = BridgeModel(
            pontoons=N, pontoon_depth=D, centroid_height=float(rng.uniform(0, D)),
            hinge_height=float(rng.uniform(0, D)),
            hinge_play=[None, 0.0, 0.002, 0.01 * np.pi][rng.integers(4)],
            buoyancy=['linear', 'nonlinear'][rng.integers(2)],
            damping_model=['critical_fraction', 'per_unit_mass'][rng.integers(2)],
            vehicle_model=['moving_mass', 'moving_force'][rng.integers(2)],
            vehicle_footprint=float(rng.choice([0.0, 0.0, 3.0, 15.0])),
            left_end=['free', 'pinned', {'stiffness': 1e6, 'damping': 1e3}][rng.integers(3)],
            right_end=['free', 'pinned'][rng.integers(2)],
            added_mass_coefficient=float(rng.uniform(0, 2)), engine='reference')
        L, l = m.bridge_length, m.pontoon_length
        xv = float(rng.choice([-0.005, 0.0, l, l * min(2, N), L, L - 0.003, rng.uniform(-5, L + 5)]))
        s = equilibrium_state(m, vehicle_x=xv, vehicle_speed=float(rng.choice([0.0, 10.0, -7.0])),
                              vehicle_mass=float(rng.choice([0.0, 50000.0, 135000.0])))
        s.vehicle_accel = float(rng.choice([0.0, 2.0, -3.0]))
        s.q[0] += 0.2 * rng.standard_normal()
        a0 = m.hinge_play if m.hinge_play is not None else 0.02
        if N > 1:
            s.q[1] = 0.02 * rng.standard_normal()
            s.q[2:] = rng.uniform(-a0, a0, N - 1)
            s.stop_side = rng.integers(-1, 2, N - 1).astype(np.int8)
        s.dq[:] = 0.3 * rng.standard_normal(N + 1)
        dt = float(rng.choice([1e-3, 5e-3, 2e-4]))
        a, b = s.copy(), s.copy()
        fast = m.replace(engine='fast')
        for _ in range(3):
            integrator.step(m, a, dt)
            integrator.step(fast, b, dt)
            assert np.array_equal(a.stop_side, b.stop_side)
        assert np.max(np.abs(a.q - b.q)) <= 1e-9 * max(np.max(np.abs(a.q)), 1e-12)
        assert np.max(np.abs(a.dq - b.dq)) <= 1e-8 * max(np.max(np.abs(a.dq)), 1e-12)
        assert np.max(np.abs(a.stop_impulse - b.stop_impulse), initial=0.0) <= \
            1e-8 * max(np.max(np.abs(a.stop_impulse), initial=0.0), 1e-9)
