"""Ensembles under hydro.model: bem (core/engines/ensemble_bem.py, fast_bem_ensemble.py).

Proves: M bem members stepped in one compiled call equal M separate :func:`fast.step`
calls on models built from explicit configuration values with each member's hinge play and
damping ratios, bit for bit (q, dq, the radiation state, stop sides and impulses, vehicle,
t, steps), through hinge stops and a vehicle on the bridge; a failed member is reported
and left untouched while the others step; parameters that have no meaning under a
database (added-mass scale, pontoon-mass scale) and malformed radiation states are refused
with a one-line InputError.
"""

import numpy as np
import pytest

from floating_bridge_twin.core import radiation as rd
from floating_bridge_twin.core.engines import fast, warm
from floating_bridge_twin.core.engines import fast_layout as fl
from floating_bridge_twin.core.engines.ensemble_bem import (bem_member_params, radiation_states,
                                                            step_bem_ensemble)
from floating_bridge_twin.core.ensemble import EnsembleState
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state

N = 5
PLAY = [0.004, 0.003, float('nan'), 0.006]
DAMP = [1.0, 0.7, 1.3, 2.0]


@pytest.fixture(scope='module')
def db(tmp_path_factory):
    warm.warm_up(bem=True)
    p = tmp_path_factory.mktemp('bemens') / 'known5.npz'
    np.savez(p, **rd.known_system_database(N))
    return str(p)


def _base(db):
    return BridgeModel(pontoons=N, hydro_model='bem', hydro_database=db, hinge_play=0.004,
                       vehicle_footprint=2.0)


def _explicit(db, i):
    b = _base(db)
    return BridgeModel(pontoons=N, hydro_model='bem', hydro_database=db, vehicle_footprint=2.0,
                       hinge_play=None if np.isnan(PLAY[i]) else PLAY[i],
                       heave_damping_ratio=b.heave_damping_ratio * DAMP[i],
                       pitch_damping_ratio=b.pitch_damping_ratio * DAMP[i])


def _states(model, M):
    rng = np.random.default_rng(3)
    out = []
    for i in range(M):
        s = equilibrium_state(model, vehicle_x=4.0 + 3.0 * i, vehicle_speed=8.0)
        s.dq[:] = 0.2 * rng.standard_normal(N + 1)
        out.append(s)
    return out


def test_members_equal_separate_fast_steps_bit_for_bit(db):
    """150 steps of 4 members (plays 3-6 mrad and none, damping x0.7-2, random rates that
    drive hinges into their stops, a 50 t vehicle on the bridge): every member's q, dq,
    radiation state, stop sides and impulses, vehicle x and speed, t and steps equal those
    of fast.step on that member's explicitly built model, bit for bit, at every step, and
    some stops were engaged (the QP path ran)."""
    base = _base(db)
    M = len(PLAY)
    par = bem_member_params(base, M, hinge_play_m=PLAY, damping_scale=DAMP)
    models = [_explicit(db, i) for i in range(M)]
    ref = _states(base, M)
    ens = EnsembleState.from_states(ref, base)
    z = radiation_states(base, M)
    stops = 0
    for _ in range(150):
        assert not step_bem_ensemble(base, ens, z, par=par).any()
        for i in range(M):
            fast.step(models[i], ref[i])
            s = ref[i]
            assert np.array_equal(ens.q[i], s.q) and np.array_equal(ens.dq[i], s.dq)
            assert np.array_equal(z[i], s.radiation)
            assert np.array_equal(ens.stop_side[i], s.stop_side)
            assert np.array_equal(ens.stop_impulse[i], s.stop_impulse)
            assert ens.vehicles[i, 0, 0] == s.vehicle_x and ens.vehicles[i, 0, 1] == s.vehicle_speed
            assert ens.t[i] == s.t and ens.steps[i] == s.steps
        stops += int(np.count_nonzero(ens.stop_side))
    assert stops > 0
    assert np.abs(z).max() > 0.0


def test_failed_member_untouched_others_step(db):
    """A member with a non-finite rate fails (a non-zero status) and keeps its
    state and radiation state; the other members step as fast.step does."""
    base = _base(db)
    ens = EnsembleState.from_states(_states(base, 3), base)
    z = radiation_states(base, 3)
    ens.dq[1, 0] = np.nan
    before = (ens.q[1].copy(), ens.dq[1].copy(), z[1].copy(), ens.t[1])
    ref = ens.member(2)
    st = step_bem_ensemble(base, ens, z)
    assert st[1] != fl.OK and st[0] == fl.OK and st[2] == fl.OK
    assert np.array_equal(ens.q[1], before[0]) and np.array_equal(z[1], before[2])
    assert np.array_equal(ens.dq[1], before[1], equal_nan=True) and ens.t[1] == before[3]
    fast.step(base, ref)
    assert np.array_equal(ens.q[2], ref.q) and np.array_equal(z[2], ref.radiation)


def test_refusals(db):
    """Added-mass and pontoon-mass scales other than 1, a coefficient model, a radiation
    state of the wrong shape or type, a parameter row with another pontoon mass (the
    database's draft): one-line InputErrors naming the argument."""
    base = _base(db)
    with pytest.raises(InputError, match='added_mass_scale: not defined under hydro.model: bem'):
        bem_member_params(base, 2, added_mass_scale=[1.0, 1.2])
    with pytest.raises(InputError, match='pontoon_mass_scale: not defined'):
        bem_member_params(base, 2, pontoon_mass_scale=1.1)
    assert bem_member_params(base, 2, added_mass_scale=1.0).shape == (2, fl.N_PARAMS)
    with pytest.raises(InputError, match="hydro.model 'coefficients' is not bem"):
        bem_member_params(BridgeModel(pontoons=N), 2)
    ens = EnsembleState.from_states(_states(base, 2), base)
    with pytest.raises(InputError, match='z must be a C-contiguous complex array of shape'):
        step_bem_ensemble(base, ens, radiation_states(base, 3))
    with pytest.raises(InputError, match='z must be'):
        step_bem_ensemble(base, ens, radiation_states(base, 2).real.copy())
    heavy = np.array(bem_member_params(base, 2))
    heavy[1, fl.P_MASS] *= 1.2
    with pytest.raises(InputError, match="par: every member must have the model's topology"):
        step_bem_ensemble(base, ens, radiation_states(base, 2), par=heavy)
