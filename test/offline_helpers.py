"""Offline references for the bag-fed twin tests (test_node, test_twin)."""

from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.io.bag_input import VehicleTracker, read_vehicle_bag


def offline_q(bag, model, vmass, steps, t0, offset):
    """q (n,) after ``steps`` steps of an offline simulate() fed the bag's inputs by the
    twin's rule (events at log time + offset ns, queried at t0 + k dt ns)."""
    events = read_vehicle_bag(bag).schedule()
    tracker = VehicleTracker(default_mass_kg=vmass)
    dt_ns = int(round(model.dt * 1e9))
    it = {'i': 0, 'k': 0}

    def schedule(_t):
        t_ns = t0 + it['k'] * dt_ns
        it['k'] += 1
        while it['i'] < len(events) and events[it['i']].t_ns + offset <= t_ns:
            e = events[it['i']]
            tracker.update(e._replace(t_ns=e.t_ns + offset, stamp_ns=e.stamp_ns + offset))
            it['i'] += 1
        e = tracker.estimate(t_ns)
        return (e.x_m, e.speed_m_s, e.mass_kg) if e.has_position else None
    res = simulate(model, speed_m_s=0.0, mass_kg=0.0, start_x_m=-1.0e6,
                   duration_s=steps * model.dt, schedule=schedule, keep_history=False)
    assert res.final_state.steps == steps
    return res.final_state.q
