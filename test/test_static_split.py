"""The static/dynamic split: the static table agrees with the independent static solve,
and the dynamic amplification tends to 1 as the speed tends to 0.

Bridge: five reference pontoons with their stops and stiff ends (short, so a table of
41 positions x (0, 50 t) settles in about a second), a 50 t point moving mass.
"""

import math

import numpy as np
import pytest

from floating_bridge_twin.analysis.split import crossing_daf, split
from floating_bridge_twin.analysis.static_table import StaticTable, static_state
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.kinematics import node_heights
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.statics import static_equilibrium

MASS = 50000.0


@pytest.fixture(scope='module')
def model():
    return BridgeModel(pontoons=5, hinge_play=0.01 * math.pi,
                       left_end={'stiffness': 1e7, 'damping': 2e5},
                       right_end={'stiffness': 1e7, 'damping': 2e5}, dt=0.01)


@pytest.fixture(scope='module')
def table(model):
    return StaticTable.for_model(model, [MASS])


def test_table_points_agree_with_statics(model, table):
    """At grid points the table is the settled twin; core.statics (force and moment
    balance per pontoon, sharing no code with the dynamics) gives the same node heights
    to 2e-5 m, with hinges on their stops (so the stop active set is exercised)."""
    worst, locked = 0.0, 0
    for j in (6, 13, 22, 31):
        x = table.x_m[j]
        ref = static_equilibrium(model, x, MASS, grid=801)
        worst = max(worst, float(np.max(np.abs(table.node_z[1, j] - ref.node_z))))
        locked += int(np.count_nonzero(ref.side))
        np.testing.assert_array_equal(table.side[1, j], ref.side)
    assert locked > 0
    assert worst < 2e-5, worst


def test_interpolation_between_points_agrees_with_statics(model, table):
    """Between grid points in x (an eighth of a pontoon apart) the interpolated deck is
    within 1 mm of the static solve at that very x (measured: 0.16 and 0.19 mm). Between
    mass columns it is not (37.5 t between 0 and 50 t: centimetres; 2.9 cm even between
    25 and 50 t: the hinges lock at different loads), which is why the twin builds the
    column of the mass it meets."""
    for x in (9.2, 17.6):
        ref = static_equilibrium(model, x, MASS, grid=801)
        err = float(np.max(np.abs(table.response(x, MASS).node_z - ref.node_z)))
        assert err < 1e-3, (x, err)
    ref = static_equilibrium(model, 21.0, 0.75 * MASS, grid=801)
    err = float(np.max(np.abs(table.response(21.0, 0.75 * MASS).node_z - ref.node_z)))
    assert err > 5e-3, err


def test_static_state_is_the_static_solve(model):
    """A single settle (off the table) equals core.statics to 2e-5 m."""
    s = static_state(model, 12.3, MASS)
    ref = static_equilibrium(model, 12.3, MASS, grid=801)
    assert float(np.max(np.abs(node_heights(s.q, model.pontoon_length) - ref.node_z))) < 2e-5


def test_split_of_a_parked_vehicle_has_no_excess(model, table):
    """Parked at a grid point and settled, the live deck is the static deck: the
    excess ahead is ~0 (< 1e-4 m) and the DAF 1 (to 1e-3)."""
    x = table.x_m[18]
    s = static_state(model, x, MASS)
    sp = split(model, table, s.q, x, MASS, 30.0)
    assert sp.static_sag_m > 0.1
    assert abs(sp.excess_ahead_m) < 1e-4
    assert sp.daf == pytest.approx(1.0, abs=1e-3)


def test_daf_tends_to_one_as_speed_tends_to_zero(model, table):
    """The crossing DAF (largest dynamic sag under the vehicle / largest static sag)
    approaches 1 as the speed falls: 1.037 at 4 m/s, 1.005 at 0.5 m/s (measured)."""
    out = [crossing_daf(model, table, v, MASS, dt_s=0.02) for v in (4.0, 0.5)]
    dev = [abs(o['daf'] - 1.0) for o in out]
    assert dev[1] < 0.5 * dev[0] and dev[1] < 0.01, out


def test_table_refuses_a_mass_above_its_grid(table):
    """A mass above the table's largest is a one-line InputError naming it in kg."""
    with pytest.raises(InputError, match='kg'):
        table.response(10.0, 2 * MASS)
