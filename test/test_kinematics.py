"""Cross-checks of floating_bridge_twin.core.kinematics (docs/physics.md sections 2-3).

The closed planar form of the chain is compared with the literal product of
elementary homogeneous matrices, the velocity matrices with finite differences of
that product along q + t dq, the velocity-only accelerations Ht_0k with its second
derivative, and the joint matrices with their frame-change definition
``L(0) = M_0k L(k) M_0k^-1``.

Configurations are seeded and large: 4..6 pontoons, angles up to 0.5 rad, rates up
to 1.5 rad/s. Finite differences are five-point central stencils of the literal
product: for the first derivative with h = 1e-4 the truncation ~h^4 f^(5)/30 is
< 1e-11 of |W| and the round-off ~eps |M| / h ~ 1e-10 m/s on |M| ~ 40 m; for the
second derivative with h = 2e-3 the truncation ~h^4 f^(6)/90 and round-off
~5 eps |M| / h^2 are both ~1e-9 of max|Ht| (|Ht| ~ 10..250 here; measured worst 1.6e-9). The
tolerance is 1e-7 relative for Ht (the brief asks ~1e-6) and 1e-9 for W.
"""

from __future__ import annotations

import numpy as np
import pytest

from floating_bridge_twin.core import homogeneous as hm
from floating_bridge_twin.core.kinematics import first_moved, kinematics, node_heights, point_world
from floating_bridge_twin.core.model import BridgeModel

SEEDS = range(8)


def literal_placements(q, l):
    """``M_0,1 = Tz(z1) Ry(th1)``, ``M_0,k = M_0,k-1 Tx(l) Ry(a_k)``, a python loop over
    homogeneous.trans_z / rot_y / trans_x."""
    N = len(q) - 1
    out = [hm.trans_z(q[0]) @ hm.rot_y(q[1])]
    for k in range(1, N):
        out.append(out[-1] @ hm.trans_x(l) @ hm.rot_y(q[k + 1]))
    return np.array(out)


def case(seed):
    rng = np.random.default_rng(seed)
    N = int(rng.integers(4, 7))
    model = BridgeModel(pontoons=N, pontoon_length=float(rng.uniform(4.0, 8.0)))
    q = np.concatenate([[rng.uniform(-1.0, 2.0)], rng.uniform(-0.5, 0.5, size=N)])
    dq = np.concatenate([[rng.uniform(-2.0, 2.0)], rng.uniform(-1.5, 1.5, size=N)])
    return model, q, dq


def d1(f, h):
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def d2(f, h):
    return (-f(2 * h) + 16 * f(h) - 30 * f(0.0) + 16 * f(-h) - f(-2 * h)) / (12 * h * h)


def rel_err(a, b):
    return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))


@pytest.mark.parametrize('seed', SEEDS)
def test_placements_equal_literal_product(seed):
    """kinematics().M_0k (closed planar form) equals the literal product
    Tz(z1) Ry(th1) Tx(l) Ry(a2) ... for every pontoon; theta and node positions agree
    with the product's rotation angle and origins (node N: far end of pontoon N)."""
    model, q, dq = case(seed)
    l = model.pontoon_length
    kin = kinematics(q, dq, l)
    M = literal_placements(q, l)
    np.testing.assert_allclose(kin.M_0k, M, atol=1e-12)
    np.testing.assert_allclose(kin.theta, np.arctan2(M[:, 0, 2], M[:, 0, 0]), atol=1e-13)
    np.testing.assert_allclose(kin.node_x[:-1], M[:, 0, 3], atol=1e-12)
    np.testing.assert_allclose(kin.node_z[:-1], M[:, 2, 3], atol=1e-12)
    end = M[-1] @ np.array([l, 0, 0, 1.0])
    assert kin.node_x[-1] == pytest.approx(end[0], abs=1e-12)
    assert kin.node_z[-1] == pytest.approx(end[2], abs=1e-12)
    np.testing.assert_allclose(node_heights(q, l), kin.node_z, atol=1e-12)
    np.testing.assert_allclose(kin.omega, np.cumsum(dq[1:]), atol=1e-14)


@pytest.mark.parametrize('seed', SEEDS)
def test_point_world_equals_literal_placement(seed):
    """point_world(kin, k, s, z) is M_0k (s, 0, z, 1) for random material points."""
    model, q, dq = case(seed)
    kin = kinematics(q, dq, model.pontoon_length)
    rng = np.random.default_rng(100 + seed)
    M = literal_placements(q, model.pontoon_length)
    k = rng.integers(0, model.pontoons, size=10)
    s = rng.uniform(0, model.pontoon_length, size=10)
    z = rng.uniform(-1.2, 0.5, size=10)
    x, zz = point_world(kin, k, s, z)
    P = np.einsum('pij,pj->pi', M[k], np.stack([s, 0 * s, z, 1 + 0 * s], axis=1))
    np.testing.assert_allclose(x, P[:, 0], atol=1e-12)
    np.testing.assert_allclose(zz, P[:, 2], atol=1e-12)


def test_first_moved():
    """first_moved: z1 and th1 move every pontoon, a_k moves pontoons k..N (0-based k-1)."""
    np.testing.assert_array_equal(first_moved(5), [0, 0, 1, 2, 3, 4])
    np.testing.assert_array_equal(first_moved(1), [0, 0])


@pytest.mark.parametrize('seed', SEEDS)
def test_joint_matrices_are_frame_changes_of_local_hinges(seed):
    """L_i (frame 0) equals M_0k L(k) M_0k^-1 with L(k) = [[y~, 0], [0, 0]] the y-revolute
    through frame k's origin (k the pontoon whose left end hinge i is; th1 is pontoon 1's),
    L_0 is the prismatic z of frame 0, and each L_j also equals dM_0k/dq_j M_0k^-1 (finite
    differences) for every pontoon k it moves, and 0 for the pontoons it does not."""
    model, q, dq = case(seed)
    l = model.pontoon_length
    kin = kinematics(q, dq, l)
    N = model.pontoons
    M = literal_placements(q, l)
    Ly = np.zeros((4, 4))
    Ly[0, 2], Ly[2, 0] = 1.0, -1.0          # y~ : y x r = (z, 0, -x)
    heave = np.zeros((4, 4))
    heave[2, 3] = 1.0
    np.testing.assert_array_equal(kin.L[0], heave)
    for i in range(1, N + 1):
        k = 0 if i == 1 else i - 1           # 0-based pontoon whose left end hinge i is
        Li = M[k] @ Ly @ np.linalg.inv(M[k])
        np.testing.assert_allclose(kin.L[i], Li, atol=1e-12)
    for j in range(N + 1):
        e = np.zeros(N + 1)
        e[j] = 1.0
        dM = d1(lambda t: literal_placements(q + t * e, l), 1e-4)
        for k in range(N):
            Lfd = dM[k] @ np.linalg.inv(M[k])
            expect = kin.L[j] if kin.first[j] <= k else np.zeros((4, 4))
            assert rel_err(Lfd, expect) < 1e-9, (j, k)


@pytest.mark.parametrize('seed', SEEDS)
def test_velocity_matrices_equal_finite_differences(seed):
    """W_0k = sum_j L_j dq_j equals dM_0k/dt M_0k^-1 along q(t) = q + t dq, by five-point
    central differences of the literal product (1e-9 of max(1, |W|))."""
    model, q, dq = case(seed)
    l = model.pontoon_length
    kin = kinematics(q, dq, l)
    M = literal_placements(q, l)
    dM = d1(lambda t: literal_placements(q + t * dq, l), 1e-4)
    W_fd = dM @ np.linalg.inv(M)
    for k in range(model.pontoons):
        assert rel_err(kin.W_0k[k], W_fd[k]) < 1e-9, k
        assert np.all(kin.W_0k[k, 3] == 0.0)
    # the pitch rate sits where the y-rotation's skew matrix has it
    np.testing.assert_allclose(kin.W_0k[:, 0, 2], kin.omega, atol=1e-13)


@pytest.mark.parametrize('seed', SEEDS)
def test_velocity_only_acceleration_equals_second_derivative(seed):
    """Ht_0k (H at ddq = 0) equals d2M_0k/dt2 M_0k^-1 along q(t) = q + t dq (five-point
    second differences, 1e-7 relative); and with an acceleration ddq, the full
    H_0k = Ht_0k + sum_j L_j ddq_j equals d2M/dt2 M^-1 along q + t dq + t^2/2 ddq."""
    model, q, dq = case(seed)
    l = model.pontoon_length
    kin = kinematics(q, dq, l)
    M = literal_placements(q, l)
    Minv = np.linalg.inv(M)
    H_fd = d2(lambda t: literal_placements(q + t * dq, l), 2e-3) @ Minv
    for k in range(model.pontoons):
        assert rel_err(kin.Ht_0k[k], H_fd[k]) < 1e-7, k
        assert np.all(kin.Ht_0k[k, 3] == 0.0)
    ddq = np.random.default_rng(200 + seed).uniform(-3, 3, size=q.shape)
    H_fd2 = d2(lambda t: literal_placements(q + t * dq + 0.5 * t * t * ddq, l), 2e-3) @ Minv
    for k in range(model.pontoons):
        moving = kin.first <= k
        H_full = kin.Ht_0k[k] + np.einsum('j,jab->ab', ddq[moving], kin.L[moving])
        assert rel_err(H_full, H_fd2[k]) < 1e-7, k


@pytest.mark.parametrize('seed', SEEDS)
def test_acceleration_follows_the_chain_formula(seed):
    """Ht_0k equals the explicit chain sum of docs/physics.md section 3,
    sum L_j^2 dq_j^2 + 2 sum_r sum_{s<r} L_s L_r dq_s dq_r over the coordinates moving k,
    written as a literal double loop (independent of the vectorised cumsum form)."""
    model, q, dq = case(seed)
    kin = kinematics(q, dq, model.pontoon_length)
    for k in range(model.pontoons):
        js = [j for j in range(len(q)) if kin.first[j] <= k]
        H = np.zeros((4, 4))
        for r in js:
            H += kin.L[r] @ kin.L[r] * dq[r] ** 2
            for s in js:
                if s < r:
                    H += 2.0 * kin.L[s] @ kin.L[r] * dq[s] * dq[r]
        assert rel_err(kin.Ht_0k[k], H) < 1e-12, k
        W = sum(kin.L[j] * dq[j] for j in js)
        assert rel_err(kin.W_0k[k], W) < 1e-13, k


@pytest.mark.parametrize('seed', [0, 1])
def test_chain_geometry_equals_kinematics_to_the_bit(seed):
    """chain_geometry (the node's per-tick positions) gives theta, node_x and node_z
    identical to kinematics()'s, bit for bit, for a random bent chain."""
    from floating_bridge_twin.core.kinematics import chain_geometry
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.05, 0.05, 40)
    q[0] = 0.7
    g = chain_geometry(q, 6.0)
    k = kinematics(q, rng.normal(size=40), 6.0)
    for f in ('theta', 'node_x', 'node_z'):
        np.testing.assert_array_equal(getattr(g, f), getattr(k, f))
