"""Convoys in the core: K moving masses (or forces), each with its footprint, in both engines.

A convoy of one must be today's single vehicle bit for bit (test_golden holds the single
vehicle itself); the loads of several vehicles must add.
"""

import numpy as np
import pytest

from floating_bridge_twin.analysis.crossing_run import column_state
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import State, equilibrium_state

ENGINES = ('reference', 'fast')


def _model(engine, **kw):
    return BridgeModel(pontoons=4, pontoon_length=2.0, hinge_play=0.01 * np.pi,
                       engine=engine, dt=0.002, left_end={'stiffness': 1e7, 'damping': 2e5},
                       **kw)


def _run(m, s, n=80):
    for _ in range(n):
        step(m, s)
    return s


@pytest.mark.parametrize('engine, kw', [('reference', dict()), ('fast', dict()),
                                        ('reference', dict(vehicle_footprint=1.5)),
                                        ('fast', dict(vehicle_footprint=1.5)),
                                        ('fast', dict(vehicle_model='moving_force'))])
def test_convoy_of_one_is_the_single_vehicle_bit_for_bit(engine, kw):
    """The column API with one vehicle, and a column whose other vehicles are massless
    or still off the bridge (behind the left end), give the very same q, dq and stop
    sides as the plain single-vehicle state, to the bit, over 80 steps crossing a
    hinge (kink impulses, landing from the shore included)."""
    m = _model(engine, **kw)
    one = _run(m, equilibrium_state(m, vehicle_x=-0.05, vehicle_speed=15.0,
                                    vehicle_mass=10000.0))
    assert one.vehicle_x > m.pontoon_length
    for masses, spacing in (([10000.0], np.nan), ([10000.0, 0.0, 0.0], 0.5),
                            ([10000.0, 8000.0], 100.0)):
        c = _run(m, column_state(m, 15.0, masses, spacing, lead_x_m=-0.05))
        assert c.extra_vehicles.shape == (len(masses) - 1, 5)
        np.testing.assert_array_equal(c.q, one.q)
        np.testing.assert_array_equal(c.dq, one.dq)
        np.testing.assert_array_equal(c.stop_side, one.stop_side)


@pytest.mark.parametrize('engine', ENGINES)
def test_two_halves_at_one_place_are_one_vehicle(engine):
    """Two moving masses of 5 t at the same place and speed load the bridge as one
    of 10 t (the loads and the vehicle mass matrix add): same motion to 1e-9 m."""
    m = _model(engine)
    one = _run(m, equilibrium_state(m, vehicle_x=1.5, vehicle_speed=5.0, vehicle_mass=10000.0))
    two = equilibrium_state(m, vehicle_x=1.5, vehicle_speed=5.0, vehicle_mass=5000.0)
    two.extra_vehicles = np.array([[1.5, 5.0, 0.0, 5000.0, 0.0]])
    _run(m, two)
    np.testing.assert_allclose(two.q, one.q, atol=1e-9)
    assert two.extra_vehicles[0, 0] == pytest.approx(two.vehicle_x)


def test_engines_agree_on_a_column():
    """A column of three (point, footprint and heavier) crossing together: the reference
    (dense, homogeneous matrices) and the fast (O(N) recursion) engines agree to 1e-8."""
    out = []
    for engine in ENGINES:
        m = _model(engine)
        s = column_state(m, 6.0, [10000.0, 6000.0, 12000.0], 2.5, lead_x_m=7.0)
        s.extra_vehicles[0, 4] = 1.5
        out.append(_run(m, s))
    np.testing.assert_allclose(out[0].q, out[1].q, atol=1e-8)
    np.testing.assert_array_equal(out[0].extra_vehicles, out[1].extra_vehicles)


def test_vehicle_rows_are_validated():
    """Bad convoy rows are one-line InputErrors naming the field and the unit."""
    m = _model('fast')
    with pytest.raises(InputError, match='mass must be >= 0 kg'):
        State(0.0, np.zeros(m.n_coordinates), np.zeros(m.n_coordinates), 0.0, 1.0, 1.0,
              extra_vehicles=[[1.0, 1.0, 0.0, -5.0, 0.0]])
    with pytest.raises(InputError, match='finite'):
        State(0.0, np.zeros(m.n_coordinates), np.zeros(m.n_coordinates), 0.0, 1.0, 1.0,
              extra_vehicles=[[np.nan, 1.0, 0.0, 5.0, 0.0]])
    with pytest.raises(InputError, match='spacing_m'):
        column_state(m, 3.0, [1.0, 2.0], 0.0)


def test_convoy_bags_hold_columns_at_the_doctrine_spacing_and_at_half():
    """bags/convoy_4x50t_*.mcap (scripts/make_convoy_bags.py) carry convoy/vehicles rows
    of four 50 t vehicles at 3 m/s, 30.5 m and 15.25 m apart front to front, in the
    contract's row layout."""
    from pathlib import Path

    from floating_bridge_twin.io.contract import TOPIC_VEHICLES
    from floating_bridge_twin.io.mcap_read import read_messages
    bags = Path(__file__).resolve().parents[1] / 'bags'
    for name, spacing in (('convoy_4x50t_30p5m', 30.5), ('convoy_4x50t_15p25m', 15.25)):
        msgs = list(read_messages(bags / f'{name}.mcap'))
        assert msgs and all(t == '/' + TOPIC_VEHICLES for t, _, _ in msgs)
        assert [d.label for d in msgs[0][2].layout.dim] == ['vehicle', 'field']
        for _, _, m in msgs[::50]:
            rows = np.array(m.data).reshape(-1, 4)
            assert rows.shape == (4, 4)
            np.testing.assert_allclose(-np.diff(rows[:, 1]), spacing, atol=1e-9)
            assert np.all(rows[:, 2] == 3.0) and np.all(rows[:, 3] == 50000.0)
