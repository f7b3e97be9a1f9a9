"""The crossing-class thresholds of a bridge: the scenario's ``crossing:`` section (pure core).

The thresholds (caution, risk, halt) per quantity and the hysteresis of the crossing
classes (analysis/crossing.py, README.md "Crossing classes") belong to the bridge: what is
a normal dynamic excess depends on how its water loads and damps it (docs/validation.md
section 0c). :class:`ClassLimits` holds them, validated; the scenario YAML's optional
``crossing:`` section sets any of them (absent keys keep the defaults) and
:class:`~floating_bridge_twin.core.model.BridgeModel` carries the result as
``crossing_limits``, the one source every crossing class of that bridge reads (the
full-step runs, the predictions and advice, the ``advise`` command, the node)::

    crossing:                              # optional; absent = the defaults below
      excess_ahead_m: [0.07, 0.10, 0.15]   # m, caution / risk / halt
      grade_percent: [6.0, 8.0, 10.0]      # %
      freeboard_m: [0.30, 0.15, 0.0]       # m (smaller is worse)
      keel_depth_m: [0.0, -0.10, -0.30]    # m (smaller is worse)
      impact_rad_s: [0.5, 1.0, 2.0]        # rad/s
      bands: {excess_ahead_m: 0.01}        # hysteresis per quantity (its unit); others kept
      hold_s: 2.0                          # s below the band before a class falls
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from floating_bridge_twin.core.errors import ConfigError

__all__ = ['QUANTITIES', 'ClassLimits', 'DEFAULT_BANDS']

#: quantity -> (unit, sign: +1 worse when bigger, -1 worse when smaller), in the order
#: the classes are assessed (analysis/crossing.py)
QUANTITIES = {'excess_ahead_m': ('m', 1.0), 'grade_percent': ('%', 1.0),
              'freeboard_m': ('m', -1.0), 'keel_depth_m': ('m', -1.0),
              'impact_rad_s': ('rad/s', 1.0)}
#: hysteresis band of each quantity (its unit)
DEFAULT_BANDS = {'excess_ahead_m': 0.01, 'grade_percent': 0.5, 'freeboard_m': 0.05,
                 'keel_depth_m': 0.02, 'impact_rad_s': 0.1}
_KEYS = (*QUANTITIES, 'bands', 'hold_s')


def _real(v, name, unit) -> float:
    """A finite real (a bool is not one; a YAML 1.1 exponent string such as '1e-2' is)."""
    if isinstance(v, bool):
        raise ConfigError(f'{name} must be a number ({unit}), got {v!r}')
    try:
        f = float(v)
    except (TypeError, ValueError) as err:
        raise ConfigError(f'{name} must be a number ({unit}), got {v!r}') from err
    if not math.isfinite(f):
        raise ConfigError(f'{name} must be finite ({unit}), got {v!r}')
    return f


def _triple(value, name, unit, sign) -> tuple:
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, '__iter__'):
        raise ConfigError(f'{name} must be three numbers (caution, risk, halt; {unit}), '
                          f'got {value!r}')
    vals = list(value)
    if len(vals) != 3:
        raise ConfigError(f'{name} must be three numbers (caution, risk, halt; {unit}), '
                          f'got {len(vals)}: {value!r}')
    t = tuple(_real(v, f'{name}[{i}]', unit) for i, v in enumerate(vals))
    if not all(sign * (b - a) > 0 for a, b in zip(t, t[1:])):
        order = 'increase' if sign > 0 else 'decrease'
        raise ConfigError(f'{name} thresholds must {order} from caution to halt ({unit}), '
                          f'got {t}')
    return t


@dataclass(frozen=True)
class ClassLimits:
    """Thresholds (caution, risk, halt) per quantity and hysteresis bands (same units).

    Defaults (README.md "Crossing classes" gives the reasoning):
    excess 4 / 8 / 15 cm; grade 6 / 8 / 10 % (a 10 % vehicle limit); freeboard
    0.30 / 0.15 / 0.0 m; keel immersion 0.0 / -0.10 / -0.30 m; impact 0.5 / 1.0 /
    2.0 rad/s; hold 2 s. ``bands`` given in part keep the other defaults. Hashable
    (the model that carries it is).
    """

    excess_ahead_m: tuple = (0.04, 0.08, 0.15)
    grade_percent: tuple = (6.0, 8.0, 10.0)
    freeboard_m: tuple = (0.30, 0.15, 0.0)
    keel_depth_m: tuple = (0.0, -0.10, -0.30)
    impact_rad_s: tuple = (0.5, 1.0, 2.0)
    bands: dict = field(default_factory=lambda: dict(DEFAULT_BANDS))
    hold_s: float = 2.0

    def __post_init__(self):
        for q, (unit, sign) in QUANTITIES.items():
            object.__setattr__(self, q, _triple(getattr(self, q), f'crossing.{q}', unit, sign))
        if not isinstance(self.bands, Mapping):
            raise ConfigError(f'crossing.bands must be a mapping of quantity -> band, got '
                              f'{self.bands!r}')
        unknown = set(self.bands) - set(QUANTITIES)
        if unknown:
            raise ConfigError(f'crossing.bands: unknown quantity {sorted(unknown)}; expected '
                              f'some of {list(QUANTITIES)}')
        bands = dict(DEFAULT_BANDS)
        for q, b in self.bands.items():
            unit = QUANTITIES[q][0]
            v = _real(b, f'crossing.bands.{q}', unit)
            if v < 0.0:
                raise ConfigError(f'crossing.bands.{q} must be >= 0 {unit}, got {v:g} {unit}')
            bands[q] = v
        object.__setattr__(self, 'bands', bands)
        h = _real(self.hold_s, 'crossing.hold_s', 's')
        if h < 0.0:
            raise ConfigError(f'crossing.hold_s must be >= 0 s, got {h:g} s')
        object.__setattr__(self, 'hold_s', h)

    def __hash__(self):
        return hash((*(getattr(self, q) for q in QUANTITIES),
                     tuple(sorted(self.bands.items())), self.hold_s))

    @classmethod
    def from_config(cls, body: Any, source: str = 'configuration') -> 'ClassLimits':
        """The limits of a scenario's ``crossing:`` mapping (module doc; None or an empty
        mapping: the defaults). Unknown keys are errors naming the file and the key."""
        if body is None:
            return cls()
        if isinstance(body, ClassLimits):
            return body
        if not isinstance(body, Mapping):
            raise ConfigError(f'{source}: section crossing must be a mapping of '
                              f'{list(_KEYS)}, got {type(body).__name__}')
        unknown = set(body) - set(_KEYS)
        if unknown:
            raise ConfigError(f'{source}: unknown key(s) crossing.{sorted(unknown)}; '
                              f'expected some of {list(_KEYS)}')
        try:
            return cls(**dict(body))
        except ConfigError as err:
            raise ConfigError(f'{source}: {err}') from err

    def to_config(self) -> dict:
        """The YAML form (lists), every key; round-trips through :meth:`from_config`."""
        out = {q: list(getattr(self, q)) for q in QUANTITIES}
        out['bands'] = dict(self.bands)
        out['hold_s'] = self.hold_s
        return out
