"""The estimator's forecast water (analysis/estimation/forecast_water.py).

Proves: the surrogate's affine mass and damping matrices equal a direct linearisation of
the fitted coefficient model (so the fit's objective is the coefficient model's own modes),
and the fit's reported periods and modal damping ratios are those of an independent modal
analysis (analysis.linear.modes) of the fitted model, close to the bem model's
frequency-dependent modes; ``auto`` picks the coefficient kernel for a coefficient
configuration, the surrogate (real time) or the bem ensemble (offline) under bem, and
refuses mismatched choices; the estimator with the bem forecast steps every member exactly
as fast.step steps that member's bem model (its play), keeps the added-mass and damping
scales at 1 through an analysis, analyses the members' radiation states with the rest
when asked (off by default; they change, stay finite and near the ensemble), and names
its water in one line.
"""

import math

import numpy as np
import pytest

from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings, TwinEstimator
from floating_bridge_twin.analysis.estimation.forecast_water import (_AffineLinear,
                                                                     choose_forecast,
                                                                     coefficient_surrogate)
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.linear import linearise, modes
from floating_bridge_twin.core import radiation as rd
from floating_bridge_twin.core.engines import fast, warm
from floating_bridge_twin.core.engines.ensemble_bem import bem_member_models
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.hydro_db import load_database
from floating_bridge_twin.core.model import BridgeModel

N = 5


@pytest.fixture(scope='module')
def bem(tmp_path_factory):
    p = tmp_path_factory.mktemp('fw') / 'known5.npz'
    np.savez(p, **rd.known_system_database(N))
    return BridgeModel(pontoons=N, hydro_model='bem', hydro_database=str(p),
                       vehicle_start_x=-3.0, vehicle_speed=6.0)


def test_surrogate_fit_is_the_coefficient_models_own_modes(bem):
    """At the fitted point the affine M and C equal linearise() of the fitted model to 1e-12
    of their size; the fit's periods and modal damping ratios equal those of modes() on
    that linearisation to 1e-9 (periods; ratios 1e-9 absolute, the modal ratio
    v^T C v / (2 w v^T M v) with eigh's vectors); and the fitted periods are within 5 % of
    the bem model's frequency-dependent ones (the fit's residual, measured 1.0-1.4 %)."""
    fit = coefficient_surrogate(bem, 4)
    m = fit.model
    assert m.hydro_model == 'coefficients'
    lin = linearise(m)
    aff = _AffineLinear(bem.replace(hydro_model='coefficients'))
    M, C = aff.matrices(fit.added_mass_coefficient, fit.added_pitch_inertia_coefficient,
                        fit.heave_damping_ratio, fit.pitch_damping_ratio)
    assert np.abs(M - lin.M).max() <= 1e-12 * np.abs(lin.M).max()
    assert np.abs(C - lin.C).max() <= 1e-12 * np.abs(lin.C).max()
    r = modes(lin)
    assert np.allclose(r.periods_s[:4], fit.periods_fit_s, rtol=1e-9, atol=0)
    from scipy.linalg import eigh
    w2, V = eigh(lin.K, lin.M)
    V = V[:, :4]
    w = np.sqrt(w2[:4])
    zeta = np.einsum('ij,ik,kj->j', V, lin.C, V) / (2 * w * np.einsum('ij,ik,kj->j', V, lin.M, V))
    assert np.allclose(zeta, fit.damping_fit, rtol=0, atol=1e-9)
    assert np.all(np.abs(fit.periods_fit_s / fit.periods_bem_s - 1) < 0.05)
    assert fit.added_mass_coefficient > 0 and math.isfinite(fit.pitch_damping_ratio)


def test_choice_and_refusals(bem):
    """auto: coefficients for a coefficient model, surrogate in real time (the default
    band_mass: A(omega_1)'s mean diagonal, omega_1 the longest bem mode's own frequency,
    interpolated here from the database file with np.interp; the configured ratios; the
    a_inf method: A_inf's mean diagonal from the file) and bem offline under bem;
    'bem' or 'surrogate' on a coefficient model, 'coefficients' on a bem model
    and unknown names are refused (InputError naming the choice)."""
    coef = BridgeModel(pontoons=N)
    assert choose_forecast(coef).water == 'coefficients'
    assert choose_forecast(coef).model is coef
    f_rt = choose_forecast(bem, 'auto', realtime=True)
    assert f_rt.water == 'surrogate' and f_rt.model.hydro_model == 'coefficients'
    assert f_rt.estimates_added_mass and not f_rt.estimates_damping
    assert choose_forecast(coef).estimates_damping
    assert f_rt.line.startswith('forecast water: coefficient surrogate of bem')
    # the default surrogate: A(omega_1)'s mean diagonal over the pontoon's mass and
    # inertia, interpolated here from the database file, and the configured damping ratios
    from floating_bridge_twin.analysis.linear_bem import frequency_dependent
    db = load_database(bem.hydro_database)
    w1 = frequency_dependent(bem)['modes'][0]['omega_rad_s']
    diag = np.array([np.interp(w1, db.omega, d) for d in np.einsum('kii->ik', db.added_mass)])
    s = f_rt.surrogate
    assert s.method == 'band_mass' and 'longest bem mode' in f_rt.line
    assert s.added_mass_coefficient == pytest.approx(diag[0::2].mean() / bem.pontoon_mass,
                                                     rel=1e-9)
    assert s.added_pitch_inertia_coefficient == pytest.approx(diag[1::2].mean()
                                                              / bem.pitch_inertia, rel=1e-9)
    assert (f_rt.model.heave_damping_ratio, f_rt.model.pitch_damping_ratio) == (
        bem.heave_damping_ratio, bem.pitch_damping_ratio)
    A = db.added_mass_inf
    s = coefficient_surrogate(bem, method='a_inf')
    assert s.added_mass_coefficient == pytest.approx(np.mean(np.diag(A)[0::2]) / bem.pontoon_mass,
                                                     rel=1e-9)
    assert s.added_pitch_inertia_coefficient == pytest.approx(
        np.mean(np.diag(A)[1::2]) / bem.pitch_inertia, rel=1e-9)
    assert (s.heave_damping_ratio, s.pitch_damping_ratio) == (
        bem.heave_damping_ratio, bem.pitch_damping_ratio)
    f_off = choose_forecast(bem, 'auto', realtime=False)
    assert f_off.water == 'bem' and f_off.model is bem and not f_off.estimates_added_mass
    with pytest.raises(InputError, match="forecast water 'bem' needs hydro.model: bem"):
        choose_forecast(coef, 'bem')
    with pytest.raises(InputError, match="'coefficients' needs hydro.model: coefficients"):
        choose_forecast(bem, 'coefficients')
    with pytest.raises(InputError, match="forecast water must be one of .* got 'panel'"):
        choose_forecast(bem, 'panel')


def test_estimator_with_bem_forecast_steps_the_bem_members(bem):
    """TwinEstimator(forecast_water='bem'): after 40 steps every member's q, dq equal
    fast.step's on that member's bem model (its engine play) from the same start, bit for
    bit; an analysis keeps the added-mass and damping scales at exactly 1 on every member
    and, with analyse_memory, updates the radiation states (analysis columns
    localised at each DOF's pontoon); a coefficient forecast has no such columns;
    ``forecast_water`` names the
    bem water."""
    warm.warm_up(bem=True)
    layout = SensorLayout(imu_pontoons=(0, 2, 4))
    est = TwinEstimator(bem, layout, EstimatorSettings(members=4, seed=1),
                        forecast_water='bem', realtime=False)
    assert est.forecast_water.startswith('forecast water: bem')
    p = np.exp(est.log_params)
    models = bem_member_models(bem, 4, hinge_play_m=est._engine_play,
                               damping_scale=np.clip(p[:, 2], 1e-3, 1e3))
    refs = [est.ens.member(i) for i in range(4)]
    est.forecast_to(40 * bem.dt, vehicle_x_m=-3.0, vehicle_speed_m_s=6.0)
    for i in range(4):
        for _ in range(40):
            fast.step(models[i], refs[i])
        assert np.array_equal(est.ens.q[i], refs[i].q)
        assert np.array_equal(est.ens.dq[i], refs[i].dq)
    z0 = est.forecast._z.copy()
    assert est.forecast.analysis_state(4)[0].shape == (4, 0)      # off by default
    est.forecast.analyse_memory = True
    cols, loc = est.forecast.analysis_state(4)
    assert cols.shape == (4, 2 * N * 2 * z0.shape[2]) and np.all(loc == np.repeat(
        np.arange(N) + 0.5, 2 * 2 * z0.shape[2]))
    y = est.predicted().mean(axis=0) + 0.05
    est.assimilate(y)
    assert np.all(est.log_params[:, 3] == 0.0) and np.all(est.log_params[:, 2] == 0.0)
    z1 = est.forecast._z
    assert np.all(np.isfinite(z1)) and not np.array_equal(z0, z1)
    # the analysis moved each member's memory within the ensemble's span (an ETKF update
    # is a combination of the members): the new mean lies in the old members' hull
    assert np.abs(z1.mean(axis=0) - z0.mean(axis=0)).max() <= 3 * np.abs(z0 - z0.mean(
        axis=0)).max()
    coef = TwinEstimator(BridgeModel(pontoons=N), layout, EstimatorSettings(members=4))
    assert coef.forecast.analysis_state(4)[0].shape == (4, 0)


def test_estimate_command_names_its_water(bem, tmp_path, capsys):
    """make-sensor-bag on a 5-pontoon bem scenario, then estimate: the JSON summary's
    ``forecast_water`` line names the bem ensemble by default (offline) and the
    surrogate with ``--forecast-water surrogate``, each with a finite score against the
    truth; ``--forecast-water coefficients`` on the bem scenario is one line, exit 2."""
    import json

    import yaml

    from floating_bridge_twin.cli.main import main
    cfg = tmp_path / 'bem5.yaml'
    cfg.write_text(yaml.safe_dump(bem.to_dict()))
    bag = tmp_path / 's.mcap'
    assert main(['make-sensor-bag', str(cfg), '--out', str(bag), '--duration', '0.5',
                 '--sensors', '0,4', '--gnss', '', '--truth', 'vehicle.mass=65000']) == 0
    capsys.readouterr()
    truth = tmp_path / 's_truth.csv'
    for flag, line in (([], 'forecast water: bem ('),
                       (['--forecast-water', 'surrogate'],
                        'forecast water: coefficient surrogate of bem')):
        assert main(['estimate', str(cfg), str(bag), '--csv', str(tmp_path / 'e.csv'),
                     '--members', '4', '--truth', str(truth)] + flag) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary['forecast_water'].startswith(line), summary['forecast_water']
        assert math.isfinite(summary['score']['rms_unmeasured_m'])
    assert main(['estimate', str(cfg), str(bag), '--csv', str(tmp_path / 'x.csv'),
                 '--forecast-water', 'coefficients']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'coefficients' needs hydro.model: coefficients" in err[0], err


def test_band_surrogate_reproduces_the_database_at_the_fit_frequency(bem):
    """The ``band`` surrogate's water equals the bem database's at its fit frequency,
    recomputed here from the database file with numpy's own interpolation: its added
    mass and pitch inertia (the coefficient model's ``added_mass``, c_m m) are the mean
    heave / pitch diagonal of A(omega) to 1e-9, and its damping constants (the
    coefficient model's ``heave_damping``, ``pitch_damping``, computed by model.py from
    the fitted ratios) are the bem model's viscous constants plus the mean diagonal of
    B(omega) to 1e-9; the fit frequency is the longest bem mode's own
    (linear_bem.frequency_dependent), and a frequency off the database is refused."""
    from floating_bridge_twin.analysis.estimation.forecast_water import band_water
    from floating_bridge_twin.analysis.linear_bem import frequency_dependent
    db = load_database(bem.hydro_database)
    fit = coefficient_surrogate(bem, method='band')
    w1 = frequency_dependent(bem)['modes'][0]['omega_rad_s']
    assert band_water(bem, w1)[4] == w1
    assert db.omega[0] < w1 < db.omega[-1]

    def diag_at(arr, dofs):
        d = np.einsum('kii->ki', arr)[:, dofs]               # (n_omega, N)
        return np.mean([np.interp(w1, db.omega, d[:, j]) for j in range(d.shape[1])])

    m = fit.model
    assert m.hydro_model == 'coefficients'
    assert m.added_mass == pytest.approx(diag_at(db.added_mass, slice(0, None, 2)), rel=1e-9)
    assert m.added_pitch_inertia == pytest.approx(diag_at(db.added_mass, slice(1, None, 2)),
                                                  rel=1e-9)
    assert m.heave_damping == pytest.approx(
        bem.heave_damping + diag_at(db.radiation_damping, slice(0, None, 2)), rel=1e-9)
    assert m.pitch_damping == pytest.approx(
        bem.pitch_damping + diag_at(db.radiation_damping, slice(1, None, 2)), rel=1e-9)
    assert fit.method == 'band'
    with pytest.raises(InputError, match='omega'):
        band_water(bem, -1.0)
