"""Ensembles (core/engines/ensemble.py): M bridges in one compiled call equal M separate
fast steps bit for bit, failed members are reported and left untouched, bad input is
refused with a one-line InputError.

The independent check of a member is :func:`fast.step` (itself checked against the dense
reference in test_fast_step) on a :class:`State` of a model built, from explicit
configuration values, with that member's parameters: nothing of the ensemble code
(member_params, EnsembleState, the kernel's member loop, its vehicle advance) is on the
reference side.
"""

import numpy as np
import pytest

from floating_bridge_twin.core import radiation as rd
from floating_bridge_twin.core.engines import fast, warm
from floating_bridge_twin.core.engines import fast_layout as fl
from floating_bridge_twin.core.engines.ensemble import (EnsembleState, member_models,
                                                        member_params, raise_failed,
                                                        step_ensemble)
from floating_bridge_twin.core.errors import InputError, NumericalError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state

#: Base model: N = 15, small hinge play so the stops engage under a 50 t vehicle.
BASE = dict(pontoons=15, hinge_play=0.004, vehicle_footprint=4.0)
#: Per-member parameters (factors on the base, play in rad; nan: no stops).
MASS = [1.0, 1.1, 0.9, 1.0, 1.05]
PLAY = [0.004, 0.003, float('nan'), 0.006, 0.004]
DAMP = [1.0, 0.7, 1.3, 1.0, 0.5]
ADDED = [1.0, 1.0, 0.8, 1.2, 1.1]


def _explicit_model(i: int) -> BridgeModel:
    """Member i's model from configuration values (not from member_models)."""
    b = BridgeModel(**BASE)
    play = None if np.isnan(PLAY[i]) else PLAY[i]
    return BridgeModel(pontoons=15, vehicle_footprint=4.0, hinge_play=play,
                       pontoon_mass=5440.0 * MASS[i],
                       heave_damping_ratio=b.heave_damping_ratio * DAMP[i],
                       pitch_damping_ratio=b.pitch_damping_ratio * DAMP[i],
                       added_mass_coefficient=b.added_mass_coefficient * ADDED[i],
                       added_pitch_inertia_coefficient=b.added_pitch_inertia_coefficient
                       * ADDED[i])


def _states(models, rng):
    """Different states per member: perturbed equilibria, one vehicle, convoys of 3 and 2,
    a vehicle about to enter, one braking."""
    out = []
    for i, m in enumerate(models):
        s = equilibrium_state(m, vehicle_x=[20.0, 35.0, -1.0, 50.0, 10.0][i],
                              vehicle_speed=[12.0, 9.0, 15.0, 6.0, 11.0][i],
                              vehicle_mass=[50e3, 40e3, 60e3, 30e3, 55e3][i])
        s.q = s.q + 1e-3 * rng.standard_normal(s.q.shape)
        s.dq = 1e-2 * rng.standard_normal(s.dq.shape)
        if i == 1:
            s.extra_vehicles = np.array([[25.0, 9.0, 0.0, 30e3, 3.0],
                                         [12.0, 9.5, 0.1, 20e3, 0.0]])
        if i == 3:
            s.extra_vehicles = np.array([[40.0, 6.0, 0.0, 25e3, 5.0]])
        if i == 4:
            s.vehicle_accel = -1.5
        out.append(s)
    return out


@pytest.fixture(scope='module', autouse=True)
def _compiled():
    warm.warm_up()


def test_ensemble_equals_separate_fast_steps_bit_for_bit_over_200_steps_with_stop_contacts():
    """Five members (different states, convoys of 1 to 3 vehicles, per-member mass, play,
    damping and added mass; one without stops) stepped 200 times by step_ensemble give
    exactly (np.array_equal) q, dq, stop sides, impulses, every vehicle row, t and steps of
    five separate fast.step runs on explicitly built models; hinge stops engage along the
    way (so the warm-started projection is covered), and member_params equals fast.params
    of those models."""
    model = BridgeModel(**BASE)
    refs = [_explicit_model(i) for i in range(5)]
    par = member_params(model, 5, pontoon_mass_scale=MASS, hinge_play_m=PLAY,
                        damping_scale=DAMP, added_mass_scale=ADDED)
    for i, r in enumerate(refs):
        assert np.array_equal(par[i], fast.params(r)), i
    assert not par.flags.writeable
    states = _states(refs, np.random.default_rng(7))
    ens = EnsembleState.from_states(states, model)
    contacts = np.zeros(5, dtype=int)
    for k in range(200):
        status = step_ensemble(model, ens, par=par)
        assert not status.any(), (k, status)
        for i, (r, s) in enumerate(zip(refs, states)):
            fast.step(r, s)
            got = ens.member(i)
            for name in ('q', 'dq', 'stop_side', 'stop_impulse', 'extra_vehicles'):
                assert np.array_equal(getattr(got, name), getattr(s, name)), (k, i, name)
            for name in ('vehicle_x', 'vehicle_speed', 'vehicle_accel', 'vehicle_mass', 't',
                         'steps'):
                assert getattr(got, name) == getattr(s, name), (k, i, name)
            contacts[i] += int(np.count_nonzero(s.stop_side))
    assert contacts[2] == 0                     # no stops on member 2
    assert np.all(contacts[[0, 1, 3, 4]] > 0), contacts
    assert ens.n_vehicles.tolist() == [1, 3, 1, 2, 1]


def test_failed_member_is_reported_and_left_untouched_while_the_others_step():
    """A member with a non-finite coordinate fails (status != 0), keeps its arrays, t and
    steps exactly; the others equal their separate steps; raise_failed names the member
    and the cause in a NumericalError, and returns None on an all-good status."""
    model = BridgeModel(**BASE)
    states = [equilibrium_state(model, vehicle_x=x, vehicle_speed=10.0)
              for x in (5.0, 30.0, 60.0)]
    states[1].dq[3] = np.nan
    ens = EnsembleState.from_states(states, model)
    before = ens.copy()
    status = step_ensemble(model, ens)
    assert status[1] != fl.OK and status[0] == fl.OK and status[2] == fl.OK
    for name in ('q', 'dq', 'stop_side', 'stop_impulse', 'vehicles', 't', 'steps'):
        assert np.array_equal(getattr(ens, name)[1], getattr(before, name)[1],
                              equal_nan=True), name
    for i in (0, 2):
        s = states[i].copy()
        fast.step(model, s)
        assert np.array_equal(ens.member(i).q, s.q) and ens.t[i] == s.t
    with pytest.raises(NumericalError, match=r'1 of 3 ensemble member\(s\) failed: 1 \('):
        raise_failed(status, ens)
    assert raise_failed(np.zeros(3, np.int8)) is None


def test_member_round_trip_and_member_models():
    """from_states then member(i) gives back each State's values (convoy rows included),
    copy() is deep, and member_models shares one model between equal members and puts
    the scaled mass where the model's derived quantities (draft) follow it."""
    model = BridgeModel(**BASE)
    s = equilibrium_state(model, vehicle_x=3.0, vehicle_speed=7.0)
    s.extra_vehicles = np.array([[1.0, 7.0, 0.0, 1e4, 2.0]])
    ens = EnsembleState.from_states([s, equilibrium_state(model)], model)
    back = ens.member(0)
    assert np.array_equal(back.q, s.q) and np.array_equal(back.extra_vehicles, s.extra_vehicles)
    assert back.vehicle_x == 3.0 and ens.member(1).extra_vehicles.shape == (0, 5)
    c = ens.copy()
    c.q[0, 0] += 1.0
    assert ens.q[0, 0] == s.q[0]
    ms = member_models(model, 3, pontoon_mass_scale=[1.0, 2.0, 1.0])
    assert ms[0] is ms[2] and ms[1].draft == pytest.approx(2.0 * model.draft, rel=1e-15)


def test_bad_input_is_refused_with_a_one_line_input_error(tmp_path):
    """A bem model, a reference-engine model, wrong par shapes or topology, bad
    per-member values, bad dt, bad ensemble arrays and bad member indices each raise an
    InputError naming the argument."""
    model = BridgeModel(**BASE)
    ens = EnsembleState.from_states([equilibrium_state(model)] * 2, model)
    path = tmp_path / 'one.npz'           # a one-pontoon bem model (known-system database)
    np.savez(path, **rd.known_system_database(1, coupled=False))
    bem = BridgeModel(pontoons=1, hydro_model='bem', hydro_database=str(path), hinge_play=None)
    ens1 = EnsembleState.from_states([equilibrium_state(bem)], bem)
    cases = [
        (lambda: step_ensemble(bem, ens1), 'hydro.model'),
        (lambda: member_params(bem, 2), 'hydro.model'),
        (lambda: step_ensemble(model.replace(engine='reference'), ens), 'solver.engine'),
        (lambda: step_ensemble(model, ens, par=np.zeros((3, fl.N_PARAMS))), 'par must'),
        (lambda: step_ensemble(model, ens, par=member_params(BridgeModel(pontoons=15,
                                                               pontoon_length=5.0), 2)),
         'topology'),
        (lambda: step_ensemble(model, ens, dt=0.0), 'dt must'),
        (lambda: member_params(model, 2, pontoon_mass_scale=[1.0, -1.0]),
         r'pontoon_mass_scale\[1\]'),
        (lambda: member_params(model, 2, hinge_play_m=[0.01, 1.0]), r'hinge_play_m\[1\]'),
        (lambda: member_params(model, 2, damping_scale=[1.0, 1.0, 1.0]), 'damping_scale'),
        (lambda: member_params(model, 0), 'M \\(members\\)'),
        (lambda: EnsembleState(np.zeros((2, 16)), np.zeros((2, 15)), 0, 0.0,
                               np.zeros((2, 1, 5)), 1, 0.0, 0), 'dq must'),
        (lambda: EnsembleState(np.zeros((2, 16)), np.zeros((2, 16)), 0, 0.0,
                               np.zeros((2, 1, 5)), 2, 0.0, 0), 'n_vehicles'),
        (lambda: EnsembleState.from_states([], model), 'at least one'),
        (lambda: ens.member(2), 'member index'),
    ]
    for fn, match in cases:
        with pytest.raises(InputError, match=match) as info:
            fn()
        assert '\n' not in str(info.value)


@pytest.mark.parametrize('variant', [
    {}, {'damping_model': 'per_unit_mass'}, {'left_end': 'pinned'},
    {'pontoon_pitch_inertia': 3.0e5, 'right_end': 'pinned'}, {'hinge_play': None}])
def test_member_params_vectorised_equals_per_member_models_bit_for_bit(variant):
    """member_params builds all members' rows in one numpy pass; every row equals
    fast.params of that member's own model (member_models: model.replace with the scaled
    configuration values, every derived constant recomputed by BridgeModel) bit for bit,
    for 32 random members under each keyword alone and all four together, with both
    damping models, pinned ends (whose damping follows the heave mass), an explicit pitch
    inertia and a model without stops (some members' play nan: no stops)."""
    model = BridgeModel(**BASE).replace(**variant)
    rng = np.random.default_rng(11)
    M = 32
    play = np.where(rng.random(M) < 0.2, np.nan, rng.uniform(0.0, 0.05, M))
    every = dict(pontoon_mass_scale=rng.uniform(0.5, 2.0, M),
                 damping_scale=rng.uniform(0.0, 3.0, M),
                 added_mass_scale=rng.uniform(0.0, 2.0, M), hinge_play_m=play)
    for kw in [{}] + [{k: v} for k, v in every.items()] + [every]:
        par = member_params(model, M, **kw)
        ref = np.array([fast.params(m) for m in member_models(model, M, **kw)])
        assert np.array_equal(par, ref), (variant, sorted(kw), np.argwhere(par != ref)[:4])
        assert not par.flags.writeable
