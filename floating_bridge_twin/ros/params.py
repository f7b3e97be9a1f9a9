"""ROS parameter declarations of the twin from its plain parameter table (runtime/params.py).

Each descriptor carries the description with its unit and, for numbers, the range as a
``FloatingPointRange`` / ``IntegerRange``, so ``ros2 param describe`` and rqt show them;
rclpy refuses a value outside it before the node's own checks run.
"""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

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
        if isinstance(default, float):
            _int_to_double(node, p)
        try:
            node.declare_parameter(p.name, default, descriptor(p))
        except (InvalidParameterTypeException, InvalidParameterValueException) as err:
            rng = f' in {p.interval} {p.unit}' if p.lo is not None else ''
            raise InputError(f'twin: invalid parameter {p.name}: must be a '
                             f'{type(default).__name__}{rng} ({err})') from err


def _int_to_double(node, p: Param) -> None:
    """A start value given as an integer for a double parameter (``-p rate_hz:=50``, or
    ``rate_hz: 100`` in a params file: YAML and rcl read both as INTEGER) is taken as the
    double (50.0), with one info line, instead of rclpy refusing its type. Only start
    values (the node's parameter overrides) are converted; a later ``ros2 param set`` of
    an integer is refused by rclpy with a one-line reason."""
    overrides = getattr(node, '_parameter_overrides', None)   # rclpy: name -> Parameter
    given = overrides.get(p.name) if overrides is not None else None
    if given is not None and given.type_ == Parameter.Type.INTEGER:
        overrides[p.name] = Parameter(p.name, Parameter.Type.DOUBLE, float(given.value))
        node.get_logger().info(f'parameter {p.name}: integer {given.value} taken as '
                               f'{float(given.value)!r} {p.unit}'.rstrip())
