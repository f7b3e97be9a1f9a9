"""Cross-checks of floating_bridge_twin.core.dynamics (docs/physics.md sections 3-4).

Everything the module computes by suffix sums and Frobenius products is rebuilt
here from definitions: the kinetic energy ``T = sum_k tr(W_0k J_0k W_0k^T)/2`` and
its Hessian (exact polarisation: T is a quadratic form in dq), the literal added-mass
sum of docs/physics.md section 4 (python loops over pontoons and coordinates), the
Newton-Euler bias with the explicit pseudo-scalar product, the Lagrange equations
by finite differences, the generalised forces ``L_m (x) Phi_h`` of literal force
matrices, the potential energies of gravity, buoyancy and end springs, and
scipy.integrate.quad integrals of buoyancy and of vehicle footprints.

Placements come from the literal product ``Tz(z1) Ry(th1) Tx(l) Ry(a2) ...``
(checked against kinematics in test_kinematics.py, as are W_0k, Ht_0k and L).
Models are small (4..6 pontoons) with randomised geometry (hinge and centroid
heights, depth, mass, pitch inertia); states are large (angles up to 0.5 rad,
rates up to 1 rad/s, heave rate up to 1 m/s).

Finite differences are five-point central stencils in q with h = 1e-3 (rad or m;
1e-4 for nonlinear buoyancy, whose potential is only piecewise smooth):
truncation ~h^4 f^(5)/30 ~ 1e-12 |f| and round-off ~eps |T| / h ~ 1e-12 |T| with
|T| ~ 1e7 J and generalised forces ~1e5..1e8, so 1e-6 relative (the brief's
target) leaves orders of margin; exact identities are checked to 1e-10..1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate

from floating_bridge_twin.core import homogeneous as hm
from floating_bridge_twin.core.dynamics import (VehicleLoad, assemble, bias, jacobian_row,
                                           mass_matrix, point_mass_matrix, project_vertical)
from floating_bridge_twin.core.hydro import buoyancy_points, buoyancy_potential
from floating_bridge_twin.core.kinematics import kinematics
from floating_bridge_twin.core.model import BridgeModel, EndSupport
from floating_bridge_twin.core.state import equilibrium_state
from floating_bridge_twin.core.vehicle import load_points

G = 9.81
SEEDS = range(6)
FD_H = 1e-3


# ------------------------------------------------------------------------------ helpers
def make_model(rng, **kw):
    N = int(rng.integers(4, 7))
    D = float(rng.uniform(1.0, 1.6))
    m = float(rng.uniform(4000.0, 7000.0))
    l = float(rng.uniform(5.0, 8.0))
    params = dict(pontoons=N, pontoon_length=l, pontoon_width=float(rng.uniform(6.0, 9.0)),
                  pontoon_depth=D, pontoon_mass=m,
                  pontoon_pitch_inertia=float(rng.uniform(0.5, 1.5) * m * (l * l + D * D) / 12),
                  centroid_height=float(rng.uniform(0.3, 0.7) * D),
                  hinge_height=float(rng.uniform(0.5, 1.0) * D))
    params.update(kw)
    return BridgeModel(**params)


def random_state(rng, model, angle=0.5, rate=1.0):
    n = model.n_coordinates
    q = np.concatenate([[rng.uniform(-1.0, 2.0)], rng.uniform(-angle, angle, size=n - 1)])
    dq = rng.uniform(-rate, rate, size=n)
    return q, dq


def literal_placements(q, l):
    out = [hm.trans_z(q[0]) @ hm.rot_y(q[1])]
    for k in range(1, len(q) - 1):
        out.append(out[-1] @ hm.trans_x(l) @ hm.rot_y(q[k + 1]))
    return np.array(out)


def first_pontoon(i):
    """b(i) - 1: first pontoon (0-based) moved by coordinate i (docs/physics.md section 3)."""
    return 0 if i <= 1 else i - 1


def literal_joints(q, l):
    """L_i in frame 0 from the hinge positions of the literal placements."""
    M = literal_placements(q, l)
    L = [hm.HEAVE_JOINT.copy()]
    for i in range(1, len(q)):
        Mk = M[first_pontoon(i)]
        L.append(hm.hinge_y_joint(Mk[0, 3], Mk[2, 3]))
    return np.array(L)


def J0_literal(model, q):
    M = literal_placements(q, model.pontoon_length)
    return np.array([Mk @ model.J_kk @ Mk.T for Mk in M])


def kinetic_energy(model, q, dq):
    """T = sum_k tr(W_0k J_0k W_0k^T) / 2 with J_0k = M J_kk M^T (literal M)."""
    W = kinematics(q, dq, model.pontoon_length).W_0k
    J0 = J0_literal(model, q)
    return 0.5 * sum(np.trace(Wk @ Jk @ Wk.T) for Wk, Jk in zip(W, J0))


def hessian_of_quadratic(T, n):
    """Exact Hessian of a quadratic form T(x) = x^T A x / 2 by polarisation."""
    E = np.eye(n)
    Ti = np.array([T(E[i]) for i in range(n)])
    A = np.empty((n, n))
    for i in range(n):
        A[i, i] = 2.0 * Ti[i]
        for j in range(i + 1, n):
            A[i, j] = A[j, i] = T(E[i] + E[j]) - Ti[i] - Ti[j]
    return A


def mass_from_T(model, q):
    return hessian_of_quadratic(lambda v: kinetic_energy(model, q, v), len(q))


def gravity_potential(model, q):
    """V = sum_k -tr(Hg J_0k)."""
    return sum(-np.trace(hm.H_GRAVITY @ Jk) for Jk in J0_literal(model, q))


def d1(f, x, h=FD_H):
    """Five-point central derivative of f(t) at t = 0 (x is the nominal point, always 0)."""
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def d2(f, h=FD_H):
    return (-f(2 * h) + 16 * f(h) - 30 * f(0.0) + 16 * f(-h) - f(-2 * h)) / (12 * h * h)


def grad(f, q, h=FD_H):
    n = len(q)
    E = np.eye(n)
    return np.array([d1(lambda t: f(q + t * E[i]), 0.0, h) for i in range(n)])


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def centroid_local(model):
    return np.array([0.5 * model.pontoon_length, 0.0,
                     model.centroid_height - model.hinge_height, 1.0])


def z_of_point(model, q, k, p_local):
    return (literal_placements(q, model.pontoon_length)[k] @ p_local)[2]


# ------------------------------------------------------------------------------ model
def test_pontoon_pseudo_inertia_matches_physics():
    """model.J_kk has mass m, centroid (l/2, 0, centroid_height - hinge_height) in frame k,
    central moments Jxx_c + Jzz_c = I with Jxx_c : Jzz_c = l^2 : D^2 (box shape)."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        model = make_model(rng)
        J = model.J_kk
        m, l, D = model.pontoon_mass, model.pontoon_length, model.pontoon_depth
        g = np.array([l / 2, 0.0, model.centroid_height - model.hinge_height])
        np.testing.assert_allclose(J, J.T, atol=0)
        assert J[3, 3] == pytest.approx(m)
        np.testing.assert_allclose(J[:3, 3] / m, g, rtol=1e-14, atol=1e-14)
        Jc = J[:3, :3] - m * np.outer(g, g)
        assert Jc[0, 0] + Jc[2, 2] == pytest.approx(model.pitch_inertia, rel=1e-12)
        assert Jc[0, 0] / Jc[2, 2] == pytest.approx(l * l / (D * D), rel=1e-12)
        assert abs(Jc[0, 2]) < 1e-9 * model.pitch_inertia


# ------------------------------------------------------------------------------ (a)
@pytest.mark.parametrize('seed', SEEDS)
def test_mass_matrix_is_hessian_of_kinetic_energy(seed):
    """mass_matrix(q, added=False) is symmetric positive definite and equals, to 1e-10
    relative, the Hessian in dq of T = sum_k tr(W_0k J_0k W_0k^T)/2 (exact polarisation of
    the quadratic form; T from kinematics' W and literal J_0k = M J_kk M^T). Also
    dq^T Mq dq / 2 = T for a random dq."""
    rng = np.random.default_rng(seed)
    model = make_model(rng)
    q, dq = random_state(rng, model)
    Mq = mass_matrix(model, q, added=False)
    np.testing.assert_array_equal(Mq, Mq.T)
    assert np.linalg.eigvalsh(Mq).min() > 0.0
    np.linalg.cholesky(Mq)
    Mh = mass_from_T(model, q)
    assert rel(Mq, Mh) < 1e-10
    assert 0.5 * dq @ Mq @ dq == pytest.approx(kinetic_energy(model, q, dq), rel=1e-11)


# ------------------------------------------------------------------------------ (b)
def literal_added_mass(model, q):
    """sum_k dm j_zk^T j_zk + dI j_thk^T j_thk with j_zk the z-rows of L_i(0) P_c and j_thk
    ones for th1, a2..ak (python loops)."""
    n = len(q)
    L = literal_joints(q, model.pontoon_length)
    M = literal_placements(q, model.pontoon_length)
    A = np.zeros((n, n))
    rows = []
    for k in range(model.pontoons):
        Pc = M[k] @ centroid_local(model)
        jz = np.zeros(n)
        jth = np.zeros(n)
        for i in range(n):
            if first_pontoon(i) <= k:
                jz[i] = (L[i] @ Pc)[2]
                if i >= 1:
                    jth[i] = 1.0
        rows.append(jz)
        A += model.added_mass * np.outer(jz, jz) + model.added_pitch_inertia * np.outer(jth, jth)
    return A, np.array(rows)


@pytest.mark.parametrize('seed', SEEDS)
def test_added_mass_equals_literal_sum(seed):
    """mass_matrix(added=True) - mass_matrix(added=False) equals the dense literal formula
    sum_k dm j_zk^T j_zk + dI j_thk^T j_thk of docs/physics.md section 4, and the j_zk built
    from L_i(0) P_c equal the finite-difference gradient of the centroid height z_c(q)."""
    rng = np.random.default_rng(10 + seed)
    model = make_model(rng, added_mass_coefficient=float(rng.uniform(0.5, 2.0)),
                       added_pitch_inertia_coefficient=float(rng.uniform(0.1, 0.5)))
    q, _ = random_state(rng, model)
    extra = mass_matrix(model, q, added=True) - mass_matrix(model, q, added=False)
    A, rows = literal_added_mass(model, q)
    assert rel(extra, A) < 1e-10
    Pc = centroid_local(model)
    for k in range(model.pontoons):
        jfd = grad(lambda qq: z_of_point(model, qq, k, Pc), q)
        assert rel(rows[k], jfd) < 1e-9
    Mt = mass_matrix(model, q)
    np.testing.assert_array_equal(Mt, Mt.T)
    np.linalg.cholesky(Mt)


# ------------------------------------------------------------------------------ (c)
def newton_euler_bias(model, q, dq):
    """C[m] = L_m (x) sum_{h >= b(m)} skew((Ht_0h - Hg) J_0h), explicit pseudo-scalar."""
    kin = kinematics(q, dq, model.pontoon_length)
    L = literal_joints(q, model.pontoon_length)
    J0 = J0_literal(model, q)
    C = np.zeros(len(q))
    for m in range(len(q)):
        Phi = sum(hm.skew((kin.Ht_0k[h] - hm.H_GRAVITY) @ J0[h])
                  for h in range(first_pontoon(m), model.pontoons))
        C[m] = hm.pseudo_scalar(L[m], Phi)
    return C


def lagrange_terms(q, dq, T, V=None):
    """d/dt(dT/d dq) - dT/dq (+ dV/dq) at ddq = 0 by finite differences, with dT/d dq from
    the exact polarised Hessian and d/dt along q(t) = q + t dq."""
    n = len(q)
    p = lambda t: hessian_of_quadratic(lambda v: T(q + t * dq, v), n) @ dq  # noqa: E731
    out = d1(p, 0.0) - grad(lambda qq: T(qq, dq), q)
    if V is not None:
        out = out + grad(V, q)
    return out


@pytest.mark.parametrize('seed', SEEDS)
def test_bias_equals_newton_euler_and_lagrange(seed):
    """bias(q, dq) equals the Newton-Euler form L_m (x) sum_{h>=b(m)} skew((Ht_0h - Hg) J_0h)
    (explicit pseudo-scalar, not the trace) to 1e-11, and the Lagrange form
    d/dt(dT/d dq) - dT/dq + dV/dq with V = sum -tr(Hg J_0k) (finite differences) to 1e-6
    relative, for the full bias and for its velocity part C(q, dq) - C(q, 0) alone."""
    rng = np.random.default_rng(20 + seed)
    model = make_model(rng)
    q, dq = random_state(rng, model)
    C = bias(model, q, dq)
    assert rel(C, newton_euler_bias(model, q, dq)) < 1e-11
    T = lambda qq, v: kinetic_energy(model, qq, v)  # noqa: E731
    C_vel = C - bias(model, q, np.zeros_like(dq))
    L_vel = lagrange_terms(q, dq, T)
    assert rel(C_vel, L_vel) < 1e-6
    C_grav = grad(lambda qq: gravity_potential(model, qq), q)
    assert rel(bias(model, q, np.zeros_like(dq)), C_grav) < 1e-6
    assert rel(C, L_vel + C_grav) < 1e-6


# ------------------------------------------------------------------------------ (d)
@pytest.mark.parametrize('seed', SEEDS)
def test_project_vertical_equals_pseudo_scalar_of_force_matrices(seed):
    """project_vertical of random vertical point forces at material points of random
    pontoons and of pitch moments equals Q[m] = sum_{h>=b(m)} L_m (x) Phi_h with Phi_h
    built by point_force_matrix (forces at their world points) + force_matrix (moment
    about +y); jacobian_row equals the finite-difference gradient of the point's height."""
    rng = np.random.default_rng(30 + seed)
    model = make_model(rng)
    q, dq = random_state(rng, model)
    l, N = model.pontoon_length, model.pontoons
    kin = kinematics(q, dq, l)
    M = literal_placements(q, l)
    L = literal_joints(q, l)
    P = 15
    pont = rng.integers(0, N, size=P)
    loc = np.stack([rng.uniform(0, l, P), np.zeros(P), rng.uniform(-1.5, 0.5, P), np.ones(P)], 1)
    world = np.einsum('pij,pj->pi', M[pont], loc)
    fz = rng.uniform(-1e5, 1e5, size=P)
    tau = rng.uniform(-1e5, 1e5, size=N)
    for with_tau in (False, True):
        Phi = np.zeros((N, 4, 4))
        for p in range(P):
            Phi[pont[p]] += hm.point_force_matrix([0.0, 0.0, fz[p]], world[p, :3])
        if with_tau:
            for h in range(N):
                Phi[h] += hm.force_matrix(np.zeros(3), [0.0, tau[h], 0.0])
        Q_lit = np.array([sum(hm.pseudo_scalar(L[m], Phi[h]) for h in range(first_pontoon(m), N))
                          for m in range(N + 1)])
        Q = project_vertical(kin, pont, world[:, 0], fz, tau if with_tau else None)
        assert rel(Q, Q_lit) < 1e-11
    for p in range(4):
        jfd = grad(lambda qq: z_of_point(model, qq, pont[p], loc[p]), q)
        assert rel(jacobian_row(kin, int(pont[p]), world[p, 0]), jfd) < 1e-9


# ------------------------------------------------------------------------------ (e)
def end_potential(model, q):
    z = np.concatenate([[q[0]], q[0] + np.cumsum(-model.pontoon_length * np.sin(np.cumsum(q[1:])))])
    z_eq = model.hinge_height - model.draft
    (kl, _), (kr, _) = model.end_constants()
    return 0.5 * kl * (z[0] - z_eq) ** 2 + 0.5 * kr * (z[-1] - z_eq) ** 2


def total_potential(model, q):
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length)
    return gravity_potential(model, q) + buoyancy_potential(kin, model) + end_potential(model, q)


def keel_profile(model, q, k):
    """World (x(s), z(s)) of pontoon k's keel line, from the literal placement."""
    Mk = literal_placements(q, model.pontoon_length)[k]
    h = model.hinge_height
    return (lambda s: (Mk @ [s, 0.0, -h, 1.0])[0]), (lambda s: (Mk @ [s, 0.0, -h, 1.0])[2])


def quad_buoyancy(model, q, k):
    """(force, x-moment, potential) of pontoon k by scipy quad of rho g B clamp(-z, 0, D)."""
    xk, zk = keel_profile(model, q, k)
    D, l = model.pontoon_depth, model.pontoon_length
    c = model.water_density * G * model.pontoon_width
    nonlinear = model.buoyancy == 'nonlinear'

    def d(s):
        return min(max(-zk(s), 0.0), D) if nonlinear else -zk(s)

    # breakpoints where -z = 0 or D (z is linear in s)
    z0, z1 = zk(0.0), zk(l)
    pts = [s for s in ((0.0 - z0) / (z1 - z0) * l if z1 != z0 else -1,
                       (-D - z0) / (z1 - z0) * l if z1 != z0 else -1) if 0 < s < l]

    def phi(z):  # phi' = -d(z), phi(0) = 0: potential per unit length / (rho g B)
        if nonlinear:
            return integrate.quad(lambda u: min(max(-u, 0.0), D), z, 0.0,
                                  points=[-D] if z < -D else None)[0]
        return 0.5 * z * z

    F = integrate.quad(lambda s: c * d(s), 0, l, points=pts or None, epsabs=0, epsrel=1e-12)[0]
    Mx = integrate.quad(lambda s: c * d(s) * xk(s), 0, l, points=pts or None,
                        epsabs=0, epsrel=1e-12)[0]
    V = integrate.quad(lambda s: c * phi(zk(s)), 0, l, points=pts or None,
                       epsabs=0, epsrel=1e-12)[0]
    return F, Mx, V


def _rest_model(rng, buoyancy, **kw):
    return make_model(rng, buoyancy=buoyancy, heave_damping_ratio=0.0, pitch_damping_ratio=0.0,
                      **kw)


@pytest.mark.parametrize('seed', SEEDS)
def test_rest_rhs_is_minus_potential_gradient_linear_buoyancy(seed):
    """With linear buoyancy, no damping and no vehicle, assemble().rhs at rest equals
    -grad(V_gravity + hydro.buoyancy_potential + end springs) by finite differences
    (1e-6 relative); spring ends (seeds >= 3) use V = k (z_end - z_eq)^2 / 2; the
    buoyancy points' total force and x-moment equal scipy quad of rho g B (-z_keel)."""
    rng = np.random.default_rng(40 + seed)
    ends = {}
    if seed >= 3:
        ends = dict(left_end=EndSupport('spring', float(rng.uniform(1e5, 1e6)), 0.0),
                    right_end=EndSupport('spring', float(rng.uniform(1e5, 1e6)), 0.0))
    model = _rest_model(rng, 'linear', **ends)
    q, _ = random_state(rng, model)
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length)
    asm = assemble(model, kin, None)
    gV = grad(lambda qq: total_potential(model, qq), q)
    assert rel(asm.rhs, -gV) < 1e-6
    x, _, fz = buoyancy_points(kin, model)
    for k in range(model.pontoons):
        F, Mx, _ = quad_buoyancy(model, q, k)
        assert fz[k].sum() == pytest.approx(F, rel=1e-10)
        assert (fz[k] * x[k]).sum() == pytest.approx(Mx, rel=1e-9, abs=1e-9 * abs(F) * 10)


def emerged_submerged_state(rng, model):
    """A configuration where pontoons leave the water and/or sink to the deck: absolute
    pitches in [-0.3, 0.3] rad (relative angles up to 0.6), heave near the equilibrium."""
    N = model.pontoons
    theta = rng.uniform(-0.3, 0.3, size=N)
    q = np.concatenate([[model.hinge_height - model.draft + rng.uniform(-0.6, 0.6)],
                        [theta[0]], np.diff(theta)])
    return q


def immersion_classes(model, q):
    """Per pontoon: does the clamp cut the keel at d = 0 (emerged part) / d = D (deck awash)?"""
    out = []
    for k in range(model.pontoons):
        _, zk = keel_profile(model, q, k)
        zs = np.array([zk(0.0), zk(model.pontoon_length)])
        out.append((np.max(zs) > 0.0, np.min(zs) < -model.pontoon_depth))
    return np.array(out)


def test_nonlinear_configurations_cover_emergence_and_submergence():
    """The seeded configurations of the nonlinear tests really exercise the clamp: some
    pontoons have a keel part out of the water, some a part below deck immersion, some
    both or neither."""
    rng_cls = []
    for seed in SEEDS:
        rng = np.random.default_rng(50 + seed)
        model = _rest_model(rng, 'nonlinear')
        rng_cls.append(immersion_classes(model, emerged_submerged_state(rng, model)))
    cls = np.concatenate(rng_cls)
    assert cls[:, 0].sum() >= 3 and cls[:, 1].sum() >= 3
    assert (~cls[:, 0] & ~cls[:, 1]).sum() >= 1


@pytest.mark.parametrize('seed', SEEDS)
def test_rest_rhs_is_minus_potential_gradient_nonlinear_buoyancy(seed):
    """With nonlinear buoyancy at partly emerged / submerged configurations, the buoyancy
    points' force, x-moment and hydro.buoyancy_potential of every pontoon equal scipy quad
    integrals of rho g B clamp(-z_keel(s), 0, D) (exact piecewise integration, 1e-10), and
    assemble().rhs at rest equals -grad(V_gravity + V_buoyancy) (finite differences, 1e-6)."""
    rng = np.random.default_rng(50 + seed)
    model = _rest_model(rng, 'nonlinear')
    q = emerged_submerged_state(rng, model)
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length)
    x, _, fz = buoyancy_points(kin, model)
    Vq = 0.0
    Fscale = model.water_density * G * model.pontoon_width * model.pontoon_length \
        * model.pontoon_depth
    for k in range(model.pontoons):
        F, Mx, V = quad_buoyancy(model, q, k)
        assert fz[k].sum() == pytest.approx(F, rel=1e-10, abs=1e-12 * Fscale)
        assert (fz[k] * x[k]).sum() == pytest.approx(Mx, rel=1e-9, abs=1e-10 * Fscale * 40)
        Vq += V
    assert buoyancy_potential(kin, model) == pytest.approx(Vq, rel=1e-10,
                                                           abs=1e-12 * Fscale * model.pontoon_depth)
    asm = assemble(model, kin, None)
    gV = grad(lambda qq: total_potential(model, qq), q, h=1e-4)
    assert rel(asm.rhs, -gV) < 1e-6


@pytest.mark.parametrize('buoyancy', ['linear', 'nonlinear'])
def test_unloaded_equilibrium_is_at_rest(buoyancy):
    """At state.equilibrium_state (level, at draft m / (rho B l)) gravity and buoyancy
    balance: assemble().rhs = 0 to round-off relative to the pontoons' weight."""
    model = make_model(np.random.default_rng(60), buoyancy=buoyancy)
    st = equilibrium_state(model)
    kin = kinematics(st.q, st.dq, model.pontoon_length)
    rhs = assemble(model, kin, None).rhs
    W = model.pontoons * model.pontoon_mass * G
    assert np.max(np.abs(rhs)) < 1e-9 * W * model.bridge_length


@pytest.mark.parametrize('seed', SEEDS)
def test_assembled_velocity_terms_are_lagrange_of_rigid_plus_added_kinetic_energy(seed):
    """With no damping and no vehicle, assemble() gives Mq = Hessian of
    T = T_rigid + sum_k (dm zc_k'^2 + dI th_k'^2)/2 (z_c from the literal placement, its
    rate by finite differences), and rhs(q, dq) - rhs(q, 0) = -(Lagrange velocity terms
    of that T): the added-mass term C += dm j_z^T (Ht P_c)_z of docs/physics.md section 4."""
    rng = np.random.default_rng(70 + seed)
    model = _rest_model(rng, 'linear')
    q, dq = random_state(rng, model)
    Pc = centroid_local(model)
    l = model.pontoon_length

    def T(qq, v):
        zc = lambda t: np.array([(Mk @ Pc)[2]  # noqa: E731
                                 for Mk in literal_placements(qq + t * v, l)])
        dzc = d1(zc, 0.0)
        om = np.cumsum(v[1:])
        return kinetic_energy(model, qq, v) + 0.5 * model.added_mass * np.sum(dzc ** 2) \
            + 0.5 * model.added_pitch_inertia * np.sum(om ** 2)

    asm = assemble(model, kinematics(q, dq, l), None)
    asm0 = assemble(model, kinematics(q, np.zeros_like(q), l), None)
    assert rel(asm.Mq, hessian_of_quadratic(lambda v: T(q, v), len(q))) < 1e-9
    assert rel(asm.rhs - asm0.rhs, -lagrange_terms(q, dq, T)) < 1e-6


# ------------------------------------------------------------------------------ (f)
def deck_local(model, s):
    return np.array([s, 0.0, model.pontoon_depth - model.hinge_height, 1.0])


@pytest.mark.parametrize('seed', SEEDS)
def test_moving_mass_vehicle_at_rest_on_deck(seed):
    """A moving-mass vehicle of mass m_v with speed 0 at material point s of pontoon k adds
    to Mq the Hessian of T_v = m_v (dz_P/dt)^2 / 2 (dz_P/dt by finite differences of the
    literal deck point along q + t dq, then exact polarisation) = m_v j^T j, and to rhs
    -m_v g j - m_v j (d2 z_P/dt2 at ddq = 0) (Lagrange); a moving force adds only the weight."""
    rng = np.random.default_rng(80 + seed)
    model = make_model(rng, vehicle_model='moving_mass')
    q, dq = random_state(rng, model)
    l = model.pontoon_length
    k = int(rng.integers(0, model.pontoons))
    s = float(rng.uniform(0.05, 0.95) * l)
    mv = float(rng.uniform(1e4, 1e5))
    veh = VehicleLoad(k * l + s, 0.0, 0.0, mv)
    kin = kinematics(q, dq, l)
    P = deck_local(model, s)
    zP = lambda qq: z_of_point(model, qq, k, P)  # noqa: E731
    Tv = lambda qq, v: 0.5 * mv * d1(lambda t: zP(qq + t * v), 0.0) ** 2  # noqa: E731
    with_v, without = assemble(model, kin, veh), assemble(model, kin, None)
    dM = with_v.Mq - without.Mq
    Hv = hessian_of_quadratic(lambda v: Tv(q, v), len(q))
    assert rel(dM, Hv) < 1e-9
    j = grad(zP, q)
    assert rel(dM, mv * np.outer(j, j)) < 1e-9
    acc = d2(lambda t: zP(q + t * dq))
    assert rel(with_v.rhs - without.rhs, -mv * G * j - mv * j * acc) < 1e-6
    assert rel(with_v.rhs - without.rhs, -mv * G * j - lagrange_terms(q, dq, Tv)) < 1e-6
    force = assemble(model.replace(vehicle_model='moving_force'), kin, veh)
    np.testing.assert_array_equal(force.Mq, without.Mq)
    assert rel(force.rhs - without.rhs, -mv * G * j) < 1e-9


@pytest.mark.parametrize('seed', SEEDS)
def test_moving_mass_vehicle_in_motion(seed):
    """A point moving mass driving along the deck (speed v, acceleration a, inside one
    pontoon) adds -m_v g j - m_v j (d2 z_P/dt2) to rhs, where z_P(t) is the literal deck
    height at the material point s + v t + a t^2 / 2 along q + t dq (finite
    differences): the Coriolis term -2 v cos(th) om and the slope term -sin(th) a."""
    rng = np.random.default_rng(90 + seed)
    model = make_model(rng, vehicle_model='moving_mass')
    q, dq = random_state(rng, model)
    l = model.pontoon_length
    k = int(rng.integers(0, model.pontoons))
    s = float(rng.uniform(0.2, 0.8) * l)
    v, a = float(rng.uniform(-15, 15)), float(rng.uniform(-2, 2))
    mv = float(rng.uniform(1e4, 1e5))
    kin = kinematics(q, dq, l)
    with_v = assemble(model, kin, VehicleLoad(k * l + s, v, a, mv))
    without = assemble(model, kin, None)
    zP = lambda t: z_of_point(model, q + t * dq, k,  # noqa: E731
                              deck_local(model, s + v * t + 0.5 * a * t * t))
    j = grad(lambda qq: z_of_point(model, qq, k, deck_local(model, s)), q)
    assert rel(with_v.rhs - without.rhs, -mv * G * j - mv * j * d2(zP)) < 1e-6


def test_footprint_load_points_integrate_linear_functions_exactly():
    """load_points of a footprint spanning several pontoons (partly off either end or not)
    give fractions summing to the share on the bridge, and sum fraction f(k, s) equals
    (1/l_v) int f over the footprint for functions linear (and cubic) along each pontoon,
    discontinuous at the nodes (scipy quad per pontoon piece)."""
    rng = np.random.default_rng(100)
    N, l = 5, 6.7
    for _ in range(30):
        lv = float(rng.uniform(0.5, 3.5 * l))
        xv = float(rng.uniform(-0.4 * lv, N * l + 0.4 * lv))
        lp = load_points(xv, lv, N, l)
        a, b = max(xv - lv / 2, 0.0), min(xv + lv / 2, N * l)
        assert lp.fraction.sum() == pytest.approx(max(b - a, 0.0) / lv, rel=1e-12, abs=1e-15)
        c = rng.normal(size=(N, 4))
        for deg in (1, 3):
            def f(k, s):
                return sum(c[k, i] * s ** i for i in range(deg + 1))
            got = sum(fr * f(k, s) for k, s, fr in zip(lp.pontoon, lp.s, lp.fraction))
            want = 0.0
            for k in range(N):
                lo, hi = max(a, k * l), min(b, (k + 1) * l)
                if hi > lo:
                    want += integrate.quad(lambda x: f(k, x - k * l), lo, hi)[0] / lv
            assert got == pytest.approx(want, rel=1e-10, abs=1e-12)
        assert np.all((lp.s >= 0) & (lp.s <= l))


@pytest.mark.parametrize('seed', range(3))
def test_footprint_vehicle_generalised_forces_and_mass(seed):
    """A footprint vehicle's weight projects to Q = -int rho_v g j(x) dx and (moving mass,
    speed 0, at rest) adds Mq += int rho_v j^T j dx over the footprint on the bridge,
    rho_v = m_v / l_v, with j(x) the finite-difference gradient of the literal deck height
    and the integral by scipy quad_vec on each pontoon's share."""
    rng = np.random.default_rng(110 + seed)
    model = make_model(rng, vehicle_model='moving_mass')
    l, N = model.pontoon_length, model.pontoons
    lv = float(rng.uniform(1.2, 2.5) * l)
    xv = float([0.1 * l, 0.5 * N * l, N * l - 0.2 * l][seed])
    model = model.replace(vehicle_footprint=lv)
    q, _ = random_state(rng, model)
    dq = np.zeros_like(q)
    mv = 6e4
    kin = kinematics(q, dq, l)
    veh = VehicleLoad(xv, 0.0, 0.0, mv)
    without = assemble(model, kin, None)
    mm = assemble(model, kin, veh)
    mf = assemble(model.replace(vehicle_model='moving_force'), kin, veh)
    a, b = max(xv - lv / 2, 0.0), min(xv + lv / 2, N * l)
    n = len(q)
    Qi = np.zeros(n)
    Mi = np.zeros((n, n))
    for k in range(N):
        lo, hi = max(a, k * l), min(b, (k + 1) * l)
        if hi <= lo:
            continue

        def jrow(x, k=k):
            return grad(lambda qq: z_of_point(model, qq, k, deck_local(model, x - k * l)), q)

        Qi += integrate.quad_vec(lambda x: -mv / lv * G * jrow(x), lo, hi)[0]
        Mi += integrate.quad_vec(lambda x: mv / lv * np.outer(jrow(x), jrow(x)), lo, hi)[0]
    assert rel(mf.rhs - without.rhs, Qi) < 1e-8
    np.testing.assert_array_equal(mf.Mq, without.Mq)
    assert rel(mm.Mq - without.Mq, Mi) < 1e-8
    assert rel(mm.rhs - without.rhs, Qi) < 1e-8


def test_point_mass_matrix_equals_literal_sum():
    """point_mass_matrix(kin, pontoons, x, m) equals sum_p m_p j_p^T j_p with j_p the
    literal z-rows of L_i P for the coordinates moving P's pontoon."""
    rng = np.random.default_rng(120)
    model = make_model(rng)
    q, dq = random_state(rng, model)
    l, N = model.pontoon_length, model.pontoons
    kin = kinematics(q, dq, l)
    L = literal_joints(q, l)
    M = literal_placements(q, l)
    pont = rng.integers(0, N, size=9)
    mass = rng.uniform(10, 1000, size=9)
    A = np.zeros((N + 1, N + 1))
    xs = []
    for p in range(9):
        Pw = M[pont[p]] @ np.array([rng.uniform(0, l), 0, rng.uniform(-1, 1), 1.0])
        xs.append(Pw[0])
        j = np.array([(L[i] @ Pw)[2] if first_pontoon(i) <= pont[p] else 0.0
                      for i in range(N + 1)])
        A += mass[p] * np.outer(j, j)
    assert rel(point_mass_matrix(kin, pont, np.array(xs), mass), A) < 1e-12
