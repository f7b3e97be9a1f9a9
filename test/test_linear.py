"""Linear analysis: single-pontoon heave period, free-hinge chain vs the dispersion formula of
docs/physics.md section 7, locked bridge, the `modes` command (issue 5)."""

import json
import math

import numpy as np
import pytest

from floating_bridge_twin.analysis import linear, linear_model
from floating_bridge_twin.cli.main import main
from floating_bridge_twin.core.model import BridgeModel


def test_single_pontoon_heave_period():
    """One free pontoon: its longest period is the heave period 2 pi sqrt((m + dm) / k_z),
    with k_z = rho g B l (docs/physics.md section 4), independent of the finite-difference
    stiffness."""
    m = BridgeModel(pontoons=1)
    r = linear.modes(linear.linearise(m))
    want = 2 * math.pi * math.sqrt((m.pontoon_mass + m.added_mass)
                                   / (m.water_density * 9.81 * m.pontoon_width * m.pontoon_length))
    assert r.periods_s[0] == pytest.approx(want, rel=1e-7)
    assert r.periods_s[0] > r.periods_s[1]


def test_linear_matrices_symmetric_and_heave_stiffness():
    """The finite-difference K and Cd are symmetric before symmetrisation would hide it (to
    FD noise), and the heave-heave stiffness of an N-pontoon bridge with free ends is
    N k_z (all pontoons ride on z1)."""
    m = BridgeModel(pontoons=5, hinge_play=None)
    q0 = np.zeros(6)
    q0[0] = m.hinge_height - m.draft
    n = 6
    K = np.empty((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1e-6
        K[:, i] = -(linear_model._rhs(m, q0 + e, np.zeros(n)) - linear_model._rhs(m, q0 - e, np.zeros(n))) / 2e-6
    assert np.max(np.abs(K - K.T)) < 1e-5 * np.max(np.abs(K))
    assert K[0, 0] == pytest.approx(5 * m.heave_stiffness, rel=1e-7)


@pytest.mark.parametrize('N', [15, 60])
def test_free_chain_matches_dispersion_formula(N):
    """A long uniform free-hinge chain (free ends, centroid and hinges on the keel so the
    pontoons move only vertically, as the formula assumes): every natural frequency
    lies in the band [sqrt(k_z/m), sqrt(k_th/I)] (added mass included), and mode j
    (ascending) is the formula at kappa = j pi / (N l), the free-free wave numbers; the
    half-wave count of its mode shape gives that same kappa."""
    m = BridgeModel(pontoons=N, centroid_height=0.0, hinge_height=0.0, hinge_play=None)
    r = linear.modes(linear.linearise(m), None, m.pontoon_length, N)
    lo = math.sqrt(m.heave_stiffness / (m.pontoon_mass + m.added_mass))
    hi = math.sqrt(m.pitch_stiffness / (m.pitch_inertia + m.added_pitch_inertia))
    w = r.omega_rad_s
    assert np.all(w >= lo * (1 - 1e-7)) and np.all(w <= hi * (1 + 1e-7))
    kappa = np.arange(N + 1) * math.pi / (N * m.pontoon_length)
    np.testing.assert_allclose(w, linear.dispersion_omega(m, kappa), rtol=1e-6)
    np.testing.assert_allclose(r.wave_numbers_rad_m, kappa, rtol=1e-12)
    # group speed d omega / d kappa between consecutive modes vs the formula's largest
    if N == 60:
        out = linear.analyse(m)
        assert out['max_group_speed_m_s'] == pytest.approx(
            out['max_group_speed_dispersion_m_s'], rel=0.01)
    # periods descending, and the undamped period is shorter than the damped one
    assert np.all(np.diff(r.periods_s) <= 0)
    assert r.damped_periods_s[0] > r.periods_s[0]


def test_reference_bridge_wave_speed_and_locked_bridge():
    """Reference bridge: the eigen-solution's least phase speed is within 3 % of the formula's
    zone-edge phase speed omega(pi/l) l / pi; locked hinges leave the rigid bridge's
    heave and pitch, whose heave period is 2 pi sqrt(sum(m+dm) / (N k_z + end springs))."""
    m = BridgeModel.from_yaml('msg_config/reference_50t_coefficients.yaml')
    out = linear.analyse(m)
    assert out['wave_speed_m_s'] == pytest.approx(out['wave_speed_dispersion_m_s'], rel=0.03)
    lk = out['locked_hinges']
    assert len(lk['periods_s']) == 2
    N = m.pontoons
    (kl, _), (kr, _) = m.end_constants()
    k = N * m.heave_stiffness + kl + kr
    # symmetric bridge and ends: heave is a mode of its own, the longer period
    T_heave = 2 * math.pi * math.sqrt(N * (m.pontoon_mass + m.added_mass) / k)
    assert lk['periods_s'][0] == pytest.approx(T_heave, rel=1e-6)
    assert linear.speed_ratio(9.0, out['wave_speed_m_s']) == pytest.approx(
        9.0 / out['wave_speed_m_s'])


def test_modes_cli_json(capsys):
    assert main(['modes', 'msg_config/reference_50t_coefficients.yaml', '--json']) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) >= {'free_hinges', 'locked_hinges', 'wave_speed_m_s'}
    p = d['free_hinges']['periods_s']
    assert p == sorted(p, reverse=True) and len(p) == 16
    assert len(d['free_hinges']['mode_shapes']) == 16 and len(d['free_hinges']['mode_shapes'][0]) == 16
    assert 'damped_periods_s' in d['free_hinges']
    assert main(['modes', 'msg_config/reference_50t_coefficients.yaml', '--speed', '15']) == 0
    text = capsys.readouterr().out
    assert 'wave speed' in text
    ratio = 15.0 / d['wave_speed_m_s']
    assert f'wave speed = {ratio:.2f}' in text
    assert main(['modes', 'no_such.yaml']) == 2
