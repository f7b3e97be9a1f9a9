"""The node's ``sensors`` section: its ROS parameters and what the twin needs from them.

A parameters file's ``sensors:`` mapping under ``twin: ros__parameters:``
(``msg_config/twin_params.yaml``) reaches the node as parameters ``sensors.<key>`` (keys
and checks: :data:`floating_bridge_twin.analysis.estimation.sensors.SENSOR_KEYS`). They
are declared read-only from the node's start values (``-p sensors.imu_pontoons:=[0,4]``
works too); none given: no sensors, the twin runs open loop as before. A bad value or an
unknown key stops the node's start with one line naming it, as any other parameter does.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor

from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings
from floating_bridge_twin.analysis.estimation.sensors import (SENSOR_KEYS, SENSORS_SECTION,
                                                               SensorLayout)
from floating_bridge_twin.core.errors import BridgeTwinError, InputError

__all__ = ['sensor_layout', 'sensor_setup']

_PREFIX = SENSORS_SECTION + '.'


def sensor_layout(node) -> SensorLayout | None:
    """Declare the node's ``sensors.*`` start values (read-only) and build the layout;
    None when there are none."""
    overrides = getattr(node, '_parameter_overrides', None) or {}    # rclpy: name -> Parameter
    names = sorted(n for n in overrides if n.startswith(_PREFIX))
    if not names:
        return None
    for n in names:
        if not node.has_parameter(n):
            key = n[len(_PREFIX):]
            unit = SENSOR_KEYS[key][1] if key in SENSOR_KEYS else ''
            node.declare_parameter(n, overrides[n].value, ParameterDescriptor(
                description=f'pontoon sensors: {key} (analysis/estimation/sensors.py)',
                read_only=True, additional_constraints=f'unit: {unit}' if unit else ''))
    section = {}
    for n in names:
        v = node.get_parameter(n).value
        section[n[len(_PREFIX):]] = list(v) if isinstance(v, (list, tuple)) or hasattr(
            v, 'tolist') else v
    try:
        return SensorLayout.from_mapping(section, source='twin parameters')
    except BridgeTwinError as err:
        raise InputError(f'twin: invalid parameter: {err}') from err


def sensor_setup(node, layout: SensorLayout | None, bag: str) -> dict:
    """The Twin's sensor keyword arguments: the layout, the ensemble's settings
    (``ensemble_members``, the vehicle-mass prior of the ``vehicle_mass`` parameter), the
    catch-up (``sensor_catch_up``, runtime/assimilation.py CatchUp) and,
    with an input bag, its sensor messages and sensor time zero."""
    if layout is None:
        return {}
    from floating_bridge_twin.io.mcap_read import read_metadata
    from floating_bridge_twin.io.sensor_input import read_sensor_events
    settings = EstimatorSettings(members=int(node.get_parameter('ensemble_members').value),
                                 mass_prior_kg=float(node.get_parameter('vehicle_mass').value))
    catch_up = node.get_parameter('sensor_catch_up').value
    if not isinstance(catch_up, bool):
        raise InputError(f'twin: invalid parameter sensor_catch_up: must be true or false, '
                         f'got {catch_up!r}')
    out = {'sensors': layout, 'sensor_settings': settings, 'sensor_events': [],
           'sensor_t0_ns': None, 'sensor_catch_up': catch_up}
    if bag:
        out['sensor_events'] = read_sensor_events(bag)
        rec = read_metadata(bag).get('floating_bridge_twin.sensor_bag', {})
        try:
            out['sensor_t0_ns'] = int(rec['t0_ns'])
        except (KeyError, ValueError, TypeError):
            pass
    return out
