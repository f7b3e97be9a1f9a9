"""ROS parameter declarations of the twin from its plain parameter table (runtime/params.py).

Each descriptor carries the description with its unit and, for numbers, the range as a
``FloatingPointRange`` / ``IntegerRange``, so ``ros2 param describe`` and rqt show them;
rclpy refuses a value outside it before the node's own checks run.
"""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.runtime.params import PARAMS, Param

__all__ = ['descriptor', 'declare_all']


def descriptor(p: Param) -> ParameterDescriptor:
    """The ROS descriptor of ``p``: description (with range and unit), unit as an
    additional constraint, range, read-only."""
    d = ParameterDescriptor(description=p.description, read_only=p.read_only,
                            additional_constraints=f'unit: {p.unit}' if p.unit else '')
    if p.lo is not None:
        if isinstance(p.default, int) and not isinstance(p.default, bool):
            d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(p.lo),
                                                         to_value=float(p.hi), step=0.0)]
    return d


def declare_all(node, defaults: dict, names=None) -> None:
    """Declare the parameters ``names`` (default: all not declared yet) of :data:`PARAMS`
    on ``node`` (``defaults`` fills those whose default is set at start); a start value
    rclpy refuses (type, range) is an InputError naming the parameter, its range and unit."""
    for p in PARAMS:
        if (names is not None and p.name not in names) or node.has_parameter(p.name):
            continue
        default = defaults.get(p.name, p.default)
        try:
            node.declare_parameter(p.name, default, descriptor(p))
        except (InvalidParameterTypeException, InvalidParameterValueException) as err:
            rng = f' in {p.interval} {p.unit}' if p.lo is not None else ''
            raise InputError(f'twin: invalid parameter {p.name}: must be a '
                             f'{type(default).__name__}{rng} ({err})') from err
