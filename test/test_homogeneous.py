"""Cross-checks of floating_bridge_twin.core.homogeneous against first principles.

Every matrix rule of docs/physics.md section 3 is checked independently: velocity and
acceleration matrices against finite differences of analytically moving frames,
the composition and frame-change rules against finite differences and point-mass
sums, the pseudo-scalar product against its trace identity and against mechanical
power, the energies against sums over point masses.

Finite differences use five-point central stencils (truncation O(h^4)). The
motions are quadratic angles and cubic translations with O(1) coefficients, so
angular rates reach ~5 rad/s and the sixth derivatives of a product of two frames
reach ~1e5: with h = 1e-3 (first derivative) the truncation is ~h^4 f^(5)/30 <
1e-9 and the round-off ~eps |M| / h ~ 1e-12; with h = 2e-3 (second derivative) the
truncation is ~h^4 f^(6)/90 ~ 1e-9 and the round-off ~5 eps |M| / h^2 ~ 1e-9
(measured worst case over the seeds: 1.4e-9 of max|H|). Comparisons therefore use
1e-8 x max(1, max|X|): one order of margin, while any wrong sign, missing term or
factor (errors of order |X|) fails by many orders.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from floating_bridge_twin.core import homogeneous as hm

H1 = 1e-3
H2 = 2e-3
TOL = 1e-8


def close(actual, desired, tol=TOL):
    """max |actual - desired| <= tol * max(1, max |desired|)."""
    actual, desired = np.asarray(actual), np.asarray(desired)
    err = np.max(np.abs(actual - desired))
    scale = max(1.0, float(np.max(np.abs(desired))))
    assert err <= tol * scale, f'error {err:.3e} > {tol:.1e} x {scale:.3e}'


def d1(f, t, h=H1):
    """Five-point central first derivative of f at t."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


def d2(f, t, h=H2):
    """Five-point central second derivative of f at t."""
    return (-f(t + 2 * h) + 16 * f(t + h) - 30 * f(t) + 16 * f(t - h) - f(t - 2 * h)) / (12 * h * h)


def unit(v):
    return v / np.linalg.norm(v)


def random_rotation(rng):
    return expm(hm.skew3(rng.normal(size=3)))


def random_position(rng, scale=3.0):
    return hm.position_matrix(random_rotation(rng), scale * rng.normal(size=3))


class MovingFrame:
    """A frame ``M(t) = [[R1(t) R2(t) R0, p(t)], [0, 1]]`` with R1, R2 rotations about
    fixed unit axes u1, u2 by quadratic angles a(t), b(t) and p(t) cubic, so that the
    angular velocity and acceleration are known in closed form:
    ``w = a' u1 + b' R1 u2``, ``alpha = a'' u1 + b'' R1 u2 + a' b' u1 x (R1 u2)``."""

    def __init__(self, rng):
        self.u1 = unit(rng.normal(size=3))
        self.u2 = unit(rng.normal(size=3))
        self.ca = rng.normal(size=3)
        self.cb = rng.normal(size=3)
        self.cp = rng.normal(size=(4, 3))
        self.R0 = random_rotation(rng)

    def _ang(self, c, t):
        return c[0] + c[1] * t + c[2] * t * t, c[1] + 2 * c[2] * t, 2 * c[2]

    def M(self, t):
        a = self._ang(self.ca, t)[0]
        b = self._ang(self.cb, t)[0]
        R = expm(a * hm.skew3(self.u1)) @ expm(b * hm.skew3(self.u2)) @ self.R0
        p = self.cp[0] + self.cp[1] * t + self.cp[2] * t ** 2 + self.cp[3] * t ** 3
        return hm.position_matrix(R, p)

    def analytic(self, t):
        """(omega, alpha, p, p', p'') at t."""
        a, da, dda = self._ang(self.ca, t)
        _, db, ddb = self._ang(self.cb, t)
        R1u2 = expm(a * hm.skew3(self.u1)) @ self.u2
        w = da * self.u1 + db * R1u2
        al = dda * self.u1 + ddb * R1u2 + da * db * np.cross(self.u1, R1u2)
        p = self.cp[0] + self.cp[1] * t + self.cp[2] * t ** 2 + self.cp[3] * t ** 3
        dp = self.cp[1] + 2 * self.cp[2] * t + 3 * self.cp[3] * t ** 2
        ddp = 2 * self.cp[2] + 6 * self.cp[3] * t
        return w, al, p, dp, ddp

    def W(self, t):
        """W from velocity_matrix with v_O = p' - w x p (the body point now at the origin)."""
        w, _, p, dp, _ = self.analytic(t)
        return hm.velocity_matrix(w, dp - np.cross(w, p))

    def H(self, t):
        """H from acceleration_matrix with a_O = p'' - alpha x p - w x (w x p)."""
        w, al, p, _, ddp = self.analytic(t)
        a_o = ddp - np.cross(al, p) - np.cross(w, np.cross(w, p))
        return hm.acceleration_matrix(al, w, a_o)


# ---------------------------------------------------------------------------------------
def test_inverse_is_exact_and_matches_lu():
    """inverse(M) is the exact rigid inverse: M^-1 M = M M^-1 = 1 to round-off, it equals
    numpy's LU inverse, and it works on a stack of matrices."""
    rng = np.random.default_rng(1)
    Ms = np.stack([random_position(rng, 50.0) for _ in range(20)])
    Mi = hm.inverse(Ms)
    eye = np.broadcast_to(np.eye(4), Ms.shape)
    # entries up to ~150 m: round-off of the products ~ 150 eps ~ 3e-14 per term
    np.testing.assert_allclose(Mi @ Ms, eye, atol=1e-11)
    np.testing.assert_allclose(Ms @ Mi, eye, atol=1e-11)
    np.testing.assert_allclose(Mi, np.linalg.inv(Ms), atol=1e-11)
    # structure [[R^T, -R^T t], [0, 1]] exactly
    np.testing.assert_array_equal(Mi[:, 3], np.broadcast_to([0, 0, 0, 1.0], (20, 4)))
    np.testing.assert_array_equal(Mi[:, :3, :3], np.swapaxes(Ms[:, :3, :3], -1, -2))


def test_elementary_placements():
    """rot_y follows the docs/physics.md sign (positive tilts +x down), trans_x/trans_z/trans
    translate, and a position matrix composes as M_ik = M_ij M_jk on points."""
    c, s = np.cos(0.3), np.sin(0.3)
    np.testing.assert_allclose(hm.rot_y(0.3)[:3, :3], [[c, 0, s], [0, 1, 0], [-s, 0, c]])
    far_end = hm.rot_y(0.3) @ np.array([1.0, 0, 0, 1])
    assert far_end[2] < 0.0
    np.testing.assert_allclose(hm.trans_x(2.0) @ [1, 2, 3, 1.0], [3, 2, 3, 1])
    np.testing.assert_allclose(hm.trans_z(-2.0) @ [1, 2, 3, 1.0], [1, 2, 1, 1])
    np.testing.assert_allclose(hm.trans([1, -1, 2.0]) @ [1, 2, 3, 1.0], [2, 1, 5, 1])
    rng = np.random.default_rng(2)
    A, B = random_position(rng), random_position(rng)
    P = np.append(rng.normal(size=3), 1.0)
    np.testing.assert_allclose((A @ B) @ P, A @ (B @ P), atol=1e-12)


@pytest.mark.parametrize('seed', range(5))
def test_velocity_matrix_is_dM_dt_M_inv(seed):
    """velocity_matrix(w, v_O) equals dM/dt M^-1 of an analytically moving frame
    (five-point finite differences), and W P is the finite-difference velocity of a
    body point P carried by the frame."""
    fr = MovingFrame(np.random.default_rng(10 + seed))
    for t in (0.0, 0.37, 0.9):
        W_fd = d1(fr.M, t) @ hm.inverse(fr.M(t))
        W = fr.W(t)
        close(W, W_fd)
        assert np.all(W[3] == 0.0)
        np.testing.assert_allclose(W[:3, :3], -W[:3, :3].T, atol=0)
        p_local = np.array([0.7, -1.3, 2.1, 1.0])
        v_fd = d1(lambda tt: fr.M(tt) @ p_local, t)
        close(W @ (fr.M(t) @ p_local), v_fd)


@pytest.mark.parametrize('seed', range(5))
def test_acceleration_matrix_is_dW_dt_plus_W2(seed):
    """acceleration_matrix(alpha, w, a_O) equals dW/dt + W^2 (W differentiated by finite
    differences) and d2M/dt2 M^-1 (second finite differences), and H P is the
    acceleration of a carried body point."""
    fr = MovingFrame(np.random.default_rng(20 + seed))
    for t in (0.0, 0.41, 0.8):
        H = fr.H(t)
        W = fr.W(t)
        close(H, d1(fr.W, t) + W @ W)
        close(H, d2(fr.M, t) @ hm.inverse(fr.M(t)))
        assert np.all(H[3] == 0.0)
        p_local = np.array([-0.4, 0.9, 1.6, 1.0])
        a_fd = d2(lambda tt: fr.M(tt) @ p_local, t)
        close(H @ (fr.M(t) @ p_local), a_fd)


@pytest.mark.parametrize('seed', range(5))
def test_composition_of_two_moving_frames(seed):
    """For M_ik(t) = M_ij(t) M_jk(t) (both moving), with W_jk, H_jk expressed in frame i
    by kinematic_to_frame: compose_velocity gives W_ik = W_ij + W_jk and
    compose_acceleration gives H_ik = H_ij + H_jk + 2 W_ij W_jk, both equal to finite
    differences of the product (dM/dt M^-1 and d2M/dt2 M^-1)."""
    rng = np.random.default_rng(30 + seed)
    fij, fjk = MovingFrame(rng), MovingFrame(rng)

    def Mik(t):
        return fij.M(t) @ fjk.M(t)

    for t in (0.0, 0.55):
        Mij = fij.M(t)
        Wjk_i = hm.kinematic_to_frame(fjk.W(t), Mij)
        Hjk_i = hm.kinematic_to_frame(fjk.H(t), Mij)
        W_ik = hm.compose_velocity(fij.W(t), Wjk_i)
        H_ik = hm.compose_acceleration(fij.H(t), Hjk_i, fij.W(t), Wjk_i)
        Minv = hm.inverse(Mik(t))
        close(W_ik, d1(Mik, t) @ Minv)
        close(H_ik, d2(Mik, t) @ Minv)
        # the factor 2 matters: without the cross term the rule would fail
        H_wrong = fij.H(t) + Hjk_i + fij.W(t) @ Wjk_i
        assert np.max(np.abs(H_wrong - H_ik)) > 1e-3


def test_revolute_joint_matrix_is_velocity_per_unit_rate():
    """revolute_joint(u, t) is the velocity matrix of a rotation about the line (u, t)
    at unit rate: for M(th) = T(t) Rot(u, th) T(-t) M0, dM/dth M^-1 = L (finite
    differences); prismatic_joint(u) is that of a unit-speed translation along u."""
    rng = np.random.default_rng(40)
    M0 = random_position(rng)
    for _ in range(4):
        u = unit(rng.normal(size=3))
        tp = rng.normal(size=3) * 2

        def M(th):
            return hm.trans(tp) @ hm.position_matrix(expm(th * hm.skew3(u)), np.zeros(3)) \
                @ hm.trans(-tp) @ M0

        th0 = rng.normal()
        close(hm.revolute_joint(u, tp), d1(M, th0) @ hm.inverse(M(th0)))
        Mp = lambda d: hm.trans(d * u) @ M0  # noqa: E731
        close(hm.prismatic_joint(3.0 * u), d1(Mp, 0.2) @ hm.inverse(Mp(0.2)))
    x, z = 3.7, -0.8
    np.testing.assert_allclose(hm.hinge_y_joint(x, z), hm.revolute_joint([0, 1, 0], [x, 0, z]),
                               atol=0)
    np.testing.assert_array_equal(hm.hinge_y_joint(x, z),
                                  [[0, 0, 1, -z], [0, 0, 0, 0], [-1, 0, 0, x], [0, 0, 0, 0]])
    np.testing.assert_array_equal(hm.HEAVE_JOINT, hm.prismatic_joint([0, 0, 1.0]))
    assert hm.HEAVE_JOINT[2, 3] == 1.0 and np.count_nonzero(hm.HEAVE_JOINT) == 1


def test_kinematic_to_frame_of_pontoon_hinge():
    """A hinge about y through a point of a pontoon frame, transformed to frame 0 by
    kinematic_to_frame(L, M_0k), equals hinge_y_joint at the transformed point; in 3D,
    revolute_joint(u, t) maps to revolute_joint(R u, M t) and prismatic u to R u."""
    rng = np.random.default_rng(41)
    for _ in range(10):
        M0k = hm.trans([rng.uniform(0, 40), 0, rng.uniform(-2, 2)]) @ hm.rot_y(rng.uniform(-.5, .5))
        p = np.array([rng.uniform(0, 7), 0.0, rng.uniform(-1.2, 0.5)])
        Lk = hm.revolute_joint([0, 1, 0], p)
        P0 = M0k @ np.append(p, 1.0)
        np.testing.assert_allclose(hm.kinematic_to_frame(Lk, M0k), hm.hinge_y_joint(P0[0], P0[2]),
                                   atol=1e-12)
        M = random_position(rng)
        u = unit(rng.normal(size=3))
        t = rng.normal(size=3)
        np.testing.assert_allclose(hm.kinematic_to_frame(hm.revolute_joint(u, t), M),
                                   hm.revolute_joint(M[:3, :3] @ u, (M @ np.append(t, 1))[:3]),
                                   atol=1e-12)
        np.testing.assert_allclose(hm.kinematic_to_frame(hm.prismatic_joint(u), M),
                                   hm.prismatic_joint(M[:3, :3] @ u), atol=1e-12)


def _points(rng, n=5):
    m = rng.uniform(0.5, 3.0, size=n)
    P = np.concatenate([rng.normal(size=(n, 3)) * 2, np.ones((n, 1))], axis=1)
    return m, P


def _J_of_points(m, P):
    return np.einsum('p,pi,pj->ij', m, P, P)


def test_pseudo_inertia_and_dynamic_to_frame_from_point_masses():
    """pseudo_inertia(m, g, J3_c) equals int P P^T dm of a set of point masses (with
    their own centroid and central second moments), and dynamic_to_frame(J, M) equals
    the same integral over the transformed points."""
    rng = np.random.default_rng(50)
    for _ in range(5):
        m, P = _points(rng)
        J = _J_of_points(m, P)
        mt = m.sum()
        g = (m[:, None] * P[:, :3]).sum(0) / mt
        r = P[:, :3] - g
        J3c = np.einsum('p,pi,pj->ij', m, r, r)
        np.testing.assert_allclose(hm.pseudo_inertia(mt, g, J3c), J, atol=1e-12)
        M = random_position(rng)
        np.testing.assert_allclose(hm.dynamic_to_frame(J, M), _J_of_points(m, P @ M.T),
                                   atol=1e-10)


def test_force_matrix_frame_change():
    """A point force matrix transforms as Phi(r) = M Phi(s) M^T: the force rotates with R
    and its point moves with M (so the torque about the new origin is right)."""
    rng = np.random.default_rng(51)
    for _ in range(5):
        f, p = rng.normal(size=3), rng.normal(size=3)
        M = random_position(rng)
        Phi_s = hm.point_force_matrix(f, p)
        np.testing.assert_allclose(hm.dynamic_to_frame(Phi_s, M),
                                   hm.point_force_matrix(M[:3, :3] @ f, (M @ np.append(p, 1))[:3]),
                                   atol=1e-12)
        np.testing.assert_allclose(Phi_s[:3, :3], hm.skew3(np.cross(p, f)))
        np.testing.assert_allclose(Phi_s[:3, 3], f)
        np.testing.assert_allclose(Phi_s[3, :3], -f)


def _random_joint(rng):
    if rng.random() < 0.3:
        return hm.prismatic_joint(rng.normal(size=3))
    return hm.revolute_joint(rng.normal(size=3), rng.normal(size=3) * 3)


def _random_H(rng):
    H = np.zeros((4, 4))
    H[:3, :] = rng.normal(size=(3, 4))
    return H


def test_pseudo_scalar_explicit_equals_trace_identity():
    """The explicit pseudo-scalar product satisfies L (x) skew(H J) = tr(H J L^T) for
    random joint matrices L (revolute and prismatic), acceleration-form H (zero last
    row, arbitrary 3x4 top) and symmetric J; it is also bilinear and symmetric."""
    rng = np.random.default_rng(60)
    for _ in range(50):
        L = _random_joint(rng)
        H = _random_H(rng)
        A = rng.normal(size=(4, 4))
        J = A @ A.T
        lhs = hm.pseudo_scalar(L, hm.skew(H @ J))
        rhs = np.trace(H @ J @ L.T)
        assert lhs == pytest.approx(rhs, rel=1e-12, abs=1e-12 * np.abs(H @ J).max())
        B1, B2 = rng.normal(size=(2, 4, 4))
        assert hm.pseudo_scalar(B1, B2) == pytest.approx(hm.pseudo_scalar(B2, B1))
        assert hm.pseudo_scalar(2 * B1 + B2, L) == pytest.approx(
            2 * hm.pseudo_scalar(B1, L) + hm.pseudo_scalar(B2, L))
    # literal definition, 1-based indices
    A, B = rng.normal(size=(2, 4, 4))
    lit = sum(A[i - 1, j - 1] * B[i - 1, j - 1]
              for i, j in ((3, 2), (1, 3), (2, 1), (1, 4), (2, 4), (3, 4)))
    assert hm.pseudo_scalar(A, B) == pytest.approx(lit, rel=1e-14)
    # vectorised over a stack
    As, Bs = rng.normal(size=(2, 7, 4, 4))
    np.testing.assert_allclose(hm.pseudo_scalar(As, Bs),
                               [hm.pseudo_scalar(a, b) for a, b in zip(As, Bs)])


def test_pseudo_scalar_of_W_and_Phi_is_power():
    """W (x) Phi is mechanical power: f.v_O + c.w for a force f and torque c about the
    origin, and sum f_i . v(P_i) for point forces f_i applied at body points P_i."""
    rng = np.random.default_rng(61)
    for _ in range(20):
        w, v = rng.normal(size=3), rng.normal(size=3)
        W = hm.velocity_matrix(w, v)
        f, c = rng.normal(size=3), rng.normal(size=3)
        assert hm.pseudo_scalar(W, hm.force_matrix(f, c)) == pytest.approx(f @ v + c @ w,
                                                                            rel=1e-12)
        fs = rng.normal(size=(4, 3))
        ps = rng.normal(size=(4, 3)) * 3
        Phi = hm.point_force_matrix(fs, ps).sum(0)
        power = sum(fi @ (W @ np.append(pi, 1))[:3] for fi, pi in zip(fs, ps))
        assert hm.pseudo_scalar(W, Phi) == pytest.approx(power, rel=1e-12, abs=1e-12)


def test_kinetic_energy_and_gravity_potential_of_point_masses():
    """kinetic_energy(W, J) equals sum 1/2 m |W P|^2 over point masses (in frame 0 and,
    the same number, in a body frame after transforming W and J); gravity_potential(J)
    equals sum m g z."""
    rng = np.random.default_rng(62)
    for _ in range(10):
        m, P = _points(rng, 6)
        W = hm.velocity_matrix(rng.normal(size=3), rng.normal(size=3))
        J = _J_of_points(m, P)
        T_pts = 0.5 * sum(mi * np.sum((W @ Pi) ** 2) for mi, Pi in zip(m, P))
        assert hm.kinetic_energy(W, J) == pytest.approx(T_pts, rel=1e-12)
        M = random_position(rng)
        Mi = hm.inverse(M)
        T_local = hm.kinetic_energy(hm.kinematic_to_frame(W, Mi), hm.dynamic_to_frame(J, Mi))
        assert T_local == pytest.approx(T_pts, rel=1e-11)
        assert hm.gravity_potential(J) == pytest.approx(hm.GRAVITY * np.sum(m * P[:, 2]),
                                                        rel=1e-12, abs=1e-12)
    assert hm.H_GRAVITY[2, 3] == -9.81 and np.count_nonzero(hm.H_GRAVITY) == 1


def test_newton_euler_and_momentum_are_point_mass_sums():
    """skew(H J) is the force system sum (m_i a_i applied at P_i) that produces the
    accelerations a_i = H P_i, and skew(W J) the momentum system sum (m_i v_i at P_i)
    (linear momentum and moment of momentum about the origin)."""
    rng = np.random.default_rng(63)
    for _ in range(10):
        m, P = _points(rng, 5)
        J = _J_of_points(m, P)
        H = _random_H(rng)
        W = hm.velocity_matrix(rng.normal(size=3), rng.normal(size=3))
        a = (P @ H.T)[:, :3]
        v = (P @ W.T)[:, :3]
        np.testing.assert_allclose(hm.newton_euler_force(H, J),
                                   hm.point_force_matrix(m[:, None] * a, P[:, :3]).sum(0),
                                   atol=1e-10)
        np.testing.assert_allclose(hm.momentum_matrix(W, J),
                                   hm.point_force_matrix(m[:, None] * v, P[:, :3]).sum(0),
                                   atol=1e-10)


def test_skew_helpers():
    """skew3 gives w~ r = w x r, unskew3 inverts it, skew(X) = X - X^T on stacks."""
    rng = np.random.default_rng(64)
    w, r = rng.normal(size=(2, 5, 3))
    np.testing.assert_allclose(np.einsum('pij,pj->pi', hm.skew3(w), r), np.cross(w, r))
    np.testing.assert_allclose(hm.unskew3(hm.skew3(w)), w)
    X = rng.normal(size=(3, 4, 4))
    np.testing.assert_allclose(hm.skew(X), X - np.swapaxes(X, 1, 2))
