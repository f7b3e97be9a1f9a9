"""Static equilibrium: the dynamic twin settles where an independent static solve says.

The static solve (floating_bridge_twin.core.statics) balances forces and moments of each
pontoon with absolute angles, hinge shear forces and stop moments as unknowns; it
shares no code with the generalised-coordinate dynamics.
"""

import numpy as np
import pytest

from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.kinematics import node_heights
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state
from floating_bridge_twin.core.statics import static_equilibrium


@pytest.mark.parametrize('kw', [dict(), dict(water_density=1000.0, pontoon_width=6.0)])
def test_unloaded_draft(kw):
    """Unloaded, the bridge floats level at draft m / (rho B l) and stays there."""
    m = BridgeModel(pontoons=5, vehicle_mass=0.0, **kw)
    assert m.draft == pytest.approx(m.pontoon_mass / (m.water_density * m.pontoon_width
                                                      * m.pontoon_length))
    s = equilibrium_state(m)
    for _ in range(500):
        step(m, s)
    keel = node_heights(s.q, m.pontoon_length) - m.hinge_height
    np.testing.assert_allclose(keel, -m.draft, atol=1e-12)
    st = static_equilibrium(m, vehicle_mass=0.0)
    np.testing.assert_allclose(st.node_z - m.hinge_height, -m.draft, atol=1e-9)


@pytest.mark.parametrize('case', [
    dict(model=dict(), x=43.0, mass=50000.0),
    dict(model=dict(vehicle_footprint=9.0, vehicle_model='moving_force'), x=40.2, mass=50000.0),
    dict(model=dict(buoyancy='linear', right_end={'stiffness': 2e6, 'damping': 1e5}),
         x=90.0, mass=30000.0),
    dict(model=dict(left_end={'stiffness': 1e7, 'damping': 2e5}), x=3.0, mass=135000.0),
])
def test_parked_vehicle_settles_at_static_solution(case):
    """A vehicle parked on the bridge: the damped dynamics (with plastic stops) settle to
    the independent static solution's node heights within 1 mm, same stops."""
    m = BridgeModel(pontoons=15, **case['model'])
    st = static_equilibrium(m, case['x'], case['mass'])
    s = equilibrium_state(m, vehicle_x=case['x'], vehicle_speed=0.0, vehicle_mass=case['mass'])
    for _ in range(8000):
        step(m, s, 2e-3)
    z = node_heights(s.q, m.pontoon_length)
    assert np.max(np.abs(z - st.node_z)) < 1e-3
    assert np.max(np.abs(s.dq)) < 1e-3
    assert np.count_nonzero(st.side) > 0
