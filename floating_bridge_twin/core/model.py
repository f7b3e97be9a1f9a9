"""The immutable, validated bridge model (the Pinocchio/MuJoCo "model" half).

``BridgeModel`` holds geometry, masses, hydrodynamic coefficients, hinge play,
end supports, the vehicle model and the solver step. It is built from keywords
or from a YAML scenario (:meth:`BridgeModel.from_yaml`, sections ``bridge``,
``water``, ``hydro``, ``vehicle``, ``solver`` and the optional ``crossing``, the bridge's
crossing-class thresholds (core/crossing_limits.py); see ``msg_config/reference_50t.yaml``).
Every value is checked at construction; an error names the field, the value
and the unit. The mutable half is :class:`floating_bridge_twin.core.state.State`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from floating_bridge_twin.core.crossing_limits import ClassLimits
from floating_bridge_twin.core.errors import ConfigError
from floating_bridge_twin.core.homogeneous import GRAVITY, pseudo_inertia

__all__ = ['EndSupport', 'BridgeModel', 'MAX_PONTOONS', 'PINNED_STIFFNESS_N_M']

#: Largest bridge accepted (pontoons); a bigger file is refused as hostile/absurd.
MAX_PONTOONS = 20000

#: A ``pinned`` end is a very stiff vertical spring to the shore (N/m), with damping
#: of 20 % of the critical value of one pontoon on it (see docs/physics.md section 4).
PINNED_STIFFNESS_N_M = 1.0e8

_FLOAT_RE = re.compile(r'^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$')
_BUOYANCY = ('nonlinear', 'linear')
_VEHICLE_MODELS = ('moving_mass', 'moving_force')
_DAMPING_MODELS = ('critical_fraction', 'per_unit_mass')
_ENGINES = ('fast', 'reference')
_HYDRO_MODELS = ('coefficients', 'bem')
#: The keys of the BEM hydrodynamics, written by :meth:`BridgeModel.to_dict` only under
#: ``hydro.model: bem`` (a coefficient model's YAML form is unchanged without them).
_BEM_KEYS = ('model', 'database', 'coupling_range')
#: The optional section of the crossing-class thresholds (ClassLimits.from_config).
_CROSSING = 'crossing'


@dataclass(frozen=True)
class EndSupport:
    """Vertical support of a bridge end: ``free``, ``pinned`` or ``spring``.

    stiffness_n_m (N/m) and damping_n_s_m (N s/m) act on the end node's height
    relative to its unloaded equilibrium (the shore ramp meets it there).
    """

    kind: str = 'free'
    stiffness_n_m: float = 0.0
    damping_n_s_m: float = 0.0

    @classmethod
    def parse(cls, value: Any, name: str) -> 'EndSupport':
        """Parse ``free`` | ``pinned`` | ``{stiffness: N/m, damping: N s/m}``."""
        if isinstance(value, EndSupport):
            return value
        if value is None or value == 'free':
            return cls('free')
        if value == 'pinned':
            return cls('pinned', PINNED_STIFFNESS_N_M, 0.0)
        if isinstance(value, Mapping):
            unknown = set(value) - {'stiffness', 'damping'}
            if unknown:
                raise ConfigError(f'{name}: unknown key(s) {sorted(unknown)}; '
                                  "expected 'stiffness' (N/m) and 'damping' (N s/m)")
            k = _number(value.get('stiffness', 0.0), f'{name}.stiffness', 'N/m', minimum=0.0)
            c = _number(value.get('damping', 0.0), f'{name}.damping', 'N s/m', minimum=0.0)
            return cls('spring', k, c)
        raise ConfigError(f"{name}: expected 'free', 'pinned' or {{stiffness: N/m, damping: N s/m}}, "
                          f'got {value!r}')

    def to_config(self):
        """The YAML form of this support."""
        if self.kind in ('free', 'pinned'):
            return self.kind
        return {'stiffness': self.stiffness_n_m, 'damping': self.damping_n_s_m}


def _number(value: Any, name: str, unit: str, *, minimum: float | None = None,
            exclusive: bool = False, maximum: float | None = None) -> float:
    """Validate a finite real number; the error names the key, the value and the unit.

    A string holding a plain decimal literal is accepted, because YAML 1.1 (PyYAML)
    reads exponents without a sign, such as ``1.0e7``, as strings.
    """
    if isinstance(value, str) and _FLOAT_RE.match(value.strip()):
        value = float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f'{name} must be a number ({unit}), got {value!r} '
                          f'of type {type(value).__name__}')
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f'{name} must be finite ({unit}), got {value!r}')
    if minimum is not None and (v < minimum or (exclusive and v == minimum)):
        rel = '>' if exclusive else '>='
        raise ConfigError(f'{name} must be {rel} {minimum:g} {unit}, got {v:g} {unit}')
    if maximum is not None and v > maximum:
        raise ConfigError(f'{name} must be <= {maximum:g} {unit}, got {v:g} {unit}')
    return v


def _choice(value: Any, name: str, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(f'{name} must be one of {list(choices)}, got {value!r}')
    return value


# YAML layout: section -> {yaml key: model field}
_SECTIONS: dict[str, dict[str, str]] = {
    'bridge': {
        'pontoons': 'pontoons', 'pontoon_length': 'pontoon_length',
        'pontoon_width': 'pontoon_width', 'pontoon_depth': 'pontoon_depth',
        'pontoon_mass': 'pontoon_mass', 'pontoon_pitch_inertia': 'pontoon_pitch_inertia',
        'centroid_height': 'centroid_height', 'hinge_height': 'hinge_height',
        'hinge_play': 'hinge_play', 'left_end': 'left_end', 'right_end': 'right_end',
    },
    'water': {'density': 'water_density', 'buoyancy': 'buoyancy'},
    'hydro': {
        'added_mass_coefficient': 'added_mass_coefficient',
        'added_pitch_inertia_coefficient': 'added_pitch_inertia_coefficient',
        'heave_damping_ratio': 'heave_damping_ratio',
        'pitch_damping_ratio': 'pitch_damping_ratio',
        'damping_model': 'damping_model',
        'model': 'hydro_model', 'database': 'hydro_database', 'coupling_range': 'coupling_range',
    },
    'vehicle': {
        'mass': 'vehicle_mass', 'model': 'vehicle_model', 'footprint': 'vehicle_footprint',
        'speed': 'vehicle_speed', 'start_x': 'vehicle_start_x',
    },
    'solver': {'dt': 'dt', 'engine': 'engine'},
}


@dataclass(frozen=True)
class BridgeModel:
    """A ribbon floating bridge: N rigid pontoons joined by hinges with free play.

    Units: lengths m, masses kg, inertia kg m^2, angles rad, density kg/m^3,
    stiffness N/m, speed m/s, time s. Heights (``centroid_height``,
    ``hinge_height``) are measured above the keel. ``hinge_play`` is alpha0,
    the half-range of the free relative angle (``None`` = no stops).
    ``pontoon_pitch_inertia`` is I about the centroid (``None`` = box formula
    ``m (l^2 + D^2) / 12``). Damping ratios are read per ``damping_model``:
    ``critical_fraction`` (default): ``c_z = 2 mu_y sqrt(k_z (m + dm))``,
    ``c_th = 2 mu_th sqrt(k_th (I + dI))``; ``per_unit_mass``:
    ``c_z = mu_y (m + dm)``, ``c_th = mu_th (I + dI)`` (1/s times inertia).
    ``engine`` (``solver.engine``): ``fast`` (default, the O(N) compiled step of
    :mod:`floating_bridge_twin.core.engines.fast`) or ``reference`` (dense pure-numpy
    step); same physics. ``crossing_limits`` (YAML section ``crossing``, a mapping or a
    :class:`~floating_bridge_twin.core.crossing_limits.ClassLimits`): the thresholds of this
    bridge's crossing classes (default: ``ClassLimits()``).
    """

    pontoons: int = 15
    pontoon_length: float = 6.7
    pontoon_width: float = 8.1
    pontoon_depth: float = 1.2
    pontoon_mass: float = 5440.0
    pontoon_pitch_inertia: float | None = None
    centroid_height: float = 0.6
    hinge_height: float = 1.2
    hinge_play: float | None = 0.01 * math.pi
    left_end: EndSupport = field(default_factory=EndSupport)
    right_end: EndSupport = field(default_factory=EndSupport)
    water_density: float = 1025.0
    buoyancy: str = 'nonlinear'
    added_mass_coefficient: float = 1.8
    added_pitch_inertia_coefficient: float = 0.28
    heave_damping_ratio: float = 0.28
    pitch_damping_ratio: float = 0.40
    damping_model: str = 'critical_fraction'
    vehicle_mass: float = 50000.0
    vehicle_model: str = 'moving_mass'
    vehicle_footprint: float = 0.0
    vehicle_speed: float = 3.0
    vehicle_start_x: float = 0.0
    dt: float = 1.0e-3
    engine: str = 'fast'
    hydro_model: str = 'coefficients'
    hydro_database: str | None = None
    coupling_range: int | None = None
    crossing_limits: ClassLimits = field(default_factory=ClassLimits)

    def __post_init__(self):
        n = self.pontoons
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or isinstance(n, float):
            raise ConfigError(f'bridge.pontoons must be an integer count, got {n!r}')
        if not 1 <= int(n) <= MAX_PONTOONS:
            raise ConfigError(f'bridge.pontoons must be between 1 and {MAX_PONTOONS}, got {n}')
        object.__setattr__(self, 'pontoons', int(n))
        pos = dict(minimum=0.0, exclusive=True)
        for key, unit in (('pontoon_length', 'm'), ('pontoon_width', 'm'), ('pontoon_depth', 'm'),
                          ('pontoon_mass', 'kg'), ('water_density', 'kg/m^3'), ('dt', 's')):
            object.__setattr__(self, key, _number(getattr(self, key), self._key(key), unit, **pos))
        if self.dt > 0.05:
            raise ConfigError(f'solver.dt must be <= 0.05 s for a stable step, got {self.dt:g} s')
        if self.pontoon_pitch_inertia is not None:
            object.__setattr__(self, 'pontoon_pitch_inertia', _number(
                self.pontoon_pitch_inertia, self._key('pontoon_pitch_inertia'), 'kg m^2', **pos))
        D = self.pontoon_depth
        for key in ('centroid_height', 'hinge_height'):
            object.__setattr__(self, key, _number(getattr(self, key), self._key(key), 'm',
                                                  minimum=0.0, maximum=D))
        if self.hinge_play is not None:
            object.__setattr__(self, 'hinge_play', _number(
                self.hinge_play, self._key('hinge_play'), 'rad', minimum=0.0, maximum=math.pi / 4))
        for key in ('added_mass_coefficient', 'added_pitch_inertia_coefficient',
                    'heave_damping_ratio', 'pitch_damping_ratio', 'vehicle_footprint'):
            unit = 'm' if key == 'vehicle_footprint' else '1'
            object.__setattr__(self, key, _number(getattr(self, key), self._key(key), unit,
                                                  minimum=0.0))
        object.__setattr__(self, 'vehicle_mass', _number(
            self.vehicle_mass, 'vehicle.mass', 'kg', minimum=0.0, maximum=1.0e7))
        object.__setattr__(self, 'vehicle_speed', _number(
            self.vehicle_speed, 'vehicle.speed', 'm/s', minimum=0.0, maximum=100.0))
        object.__setattr__(self, 'vehicle_start_x', _number(
            self.vehicle_start_x, 'vehicle.start_x', 'm'))
        object.__setattr__(self, 'buoyancy', _choice(self.buoyancy, 'water.buoyancy', _BUOYANCY))
        object.__setattr__(self, 'vehicle_model',
                           _choice(self.vehicle_model, 'vehicle.model', _VEHICLE_MODELS))
        object.__setattr__(self, 'damping_model',
                           _choice(self.damping_model, 'hydro.damping_model', _DAMPING_MODELS))
        object.__setattr__(self, 'engine', _choice(self.engine, 'solver.engine', _ENGINES))
        object.__setattr__(self, 'left_end', EndSupport.parse(self.left_end, 'bridge.left_end'))
        object.__setattr__(self, 'right_end', EndSupport.parse(self.right_end, 'bridge.right_end'))
        self._check_hydro()
        object.__setattr__(self, 'crossing_limits',
                           ClassLimits.from_config(self.crossing_limits, 'crossing_limits'))

    def _check_hydro(self):
        """``hydro.model``: ``coefficients`` (default) or ``bem`` with ``hydro.database``
        (an absolute path here; :meth:`from_yaml` resolves a relative one from the YAML
        file's folder) and ``hydro.coupling_range`` (pontoons, default every distance of
        the database). Under ``bem`` the database is loaded and checked against the bridge
        now, so a missing or mismatched one fails at construction (docs/physics.md
        section 10)."""
        object.__setattr__(self, 'hydro_model',
                           _choice(self.hydro_model, 'hydro.model', _HYDRO_MODELS))
        db = self.hydro_database
        if db is not None:
            if not isinstance(db, (str, Path)) or not str(db):
                raise ConfigError(f'hydro.database must be a path to a .npz file, got {db!r}')
            object.__setattr__(self, 'hydro_database', str(db))
        cr = self.coupling_range
        if cr is not None:
            if isinstance(cr, bool) or not isinstance(cr, (int, np.integer)) or cr < 0:
                raise ConfigError(f'hydro.coupling_range must be an integer >= 0 (pontoons), '
                                  f'got {cr!r}')
            object.__setattr__(self, 'coupling_range', int(cr))
        if self.hydro_model == 'bem':
            if self.hydro_database is None:
                raise ConfigError('hydro.model: bem needs hydro.database: PATH (a .npz made by '
                                  '`floating-bridge-twin hydro CONFIG --out DB.npz`)')
            self.radiation  # noqa: B018 - load and validate now

    # ------------------------------------------------------------------ config
    @staticmethod
    def _key(field_name: str) -> str:
        for section, keys in _SECTIONS.items():
            for yaml_key, fname in keys.items():
                if fname == field_name:
                    return f'{section}.{yaml_key}'
        return field_name

    @classmethod
    def from_dict(cls, config: Mapping[str, Any], *, source: str = 'configuration',
                  base_dir: str | Path | None = None) -> 'BridgeModel':
        """Build from the nested YAML mapping; unknown sections or keys are errors. A
        relative ``hydro.database`` is taken from ``base_dir`` (default: the working
        directory)."""
        if not isinstance(config, Mapping):
            raise ConfigError(f'{source}: top level must be a mapping of sections '
                              f'{list(_SECTIONS)}, got {type(config).__name__}')
        kwargs: dict[str, Any] = {}
        for section, body in config.items():
            if section == _CROSSING:
                kwargs['crossing_limits'] = ClassLimits.from_config(body, source)
                continue
            if section not in _SECTIONS:
                raise ConfigError(f'{source}: unknown section {section!r}; '
                                  f'expected one of {[*_SECTIONS, _CROSSING]}')
            if body is None:
                continue
            if not isinstance(body, Mapping):
                raise ConfigError(f'{source}: section {section!r} must be a mapping, '
                                  f'got {type(body).__name__}')
            for key, value in body.items():
                if key not in _SECTIONS[section]:
                    raise ConfigError(f'{source}: unknown key {section}.{key}; expected one of '
                                      f'{sorted(_SECTIONS[section])}')
                kwargs[_SECTIONS[section][key]] = value
        db = kwargs.get('hydro_database')
        if isinstance(db, str) and db and not Path(db).is_absolute():
            kwargs['hydro_database'] = str((Path(base_dir or '.') / db).resolve())
        return cls(**kwargs)

    @classmethod
    def from_yaml(cls, path: str | Path) -> 'BridgeModel':
        """Load a scenario YAML file (safe loader; errors name the file and key)."""
        from floating_bridge_twin.core.config import load_yaml_mapping
        data = load_yaml_mapping(path)
        return cls.from_dict(data, source=str(path), base_dir=Path(path).resolve().parent)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The nested YAML form (round-trips through :meth:`from_dict`); the ``crossing``
        section only when its limits are not the defaults (so a scenario without one keeps
        its form)."""
        out: dict[str, dict[str, Any]] = {}
        for section, keys in _SECTIONS.items():
            out[section] = {}
            for yaml_key, fname in keys.items():
                if section == 'hydro' and yaml_key in _BEM_KEYS and self.hydro_model != 'bem':
                    continue
                v = getattr(self, fname)
                out[section][yaml_key] = v.to_config() if isinstance(v, EndSupport) else v
        if self.crossing_limits != ClassLimits():
            out[_CROSSING] = self.crossing_limits.to_config()
        return out

    def replace(self, **changes) -> 'BridgeModel':
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------ derived (SI)
    @property
    def n_coordinates(self) -> int:
        """n = N + 1 generalised coordinates ``q = (z1, th1, a2..aN)``."""
        return self.pontoons + 1

    @property
    def bridge_length(self) -> float:
        """Length of the bridge at rest, N l (m)."""
        return self.pontoons * self.pontoon_length

    @property
    def has_stops(self) -> bool:
        """True when hinges have a finite free play (stops)."""
        return self.hinge_play is not None

    @cached_property
    def pitch_inertia(self) -> float:
        """I, pitch inertia of one pontoon about its centroid (kg m^2)."""
        if self.pontoon_pitch_inertia is not None:
            return self.pontoon_pitch_inertia
        l, D = self.pontoon_length, self.pontoon_depth
        return self.pontoon_mass * (l * l + D * D) / 12.0

    @cached_property
    def added_mass(self) -> float:
        """dm = c_m m, heave added mass of one pontoon (kg); 0 under ``hydro.model: bem``
        (A_inf and the memory force replace it, docs/physics.md section 10)."""
        if self.hydro_model == 'bem':
            return 0.0
        return self.added_mass_coefficient * self.pontoon_mass

    @cached_property
    def added_pitch_inertia(self) -> float:
        """dI = c_I I, added pitch inertia of one pontoon (kg m^2); 0 under ``bem``."""
        if self.hydro_model == 'bem':
            return 0.0
        return self.added_pitch_inertia_coefficient * self.pitch_inertia

    @cached_property
    def radiation(self):
        """The memory-force realisation (:class:`radiation.Radiation`) of ``hydro.database``
        on this bridge, or None for the coefficient model. Cached per database file
        (path, size, mtime), pontoon count and coupling range."""
        if self.hydro_model != 'bem':
            return None
        from floating_bridge_twin.core.cummins import radiation_for
        return radiation_for(self)

    @cached_property
    def heave_stiffness(self) -> float:
        """k_z = rho g B l, linear heave stiffness of one pontoon (N/m)."""
        return self.water_density * GRAVITY * self.pontoon_width * self.pontoon_length

    @cached_property
    def pitch_stiffness(self) -> float:
        """k_th = rho g B l^3 / 12, linear pitch stiffness of one pontoon (N m/rad)."""
        return self.heave_stiffness * self.pontoon_length ** 2 / 12.0

    @cached_property
    def heave_damping(self) -> float:
        """c_z, heave damping on the centroid's vertical speed (N s/m)."""
        mz = self.pontoon_mass + self.added_mass
        if self.damping_model == 'per_unit_mass':
            return self.heave_damping_ratio * mz
        return 2.0 * self.heave_damping_ratio * math.sqrt(self.heave_stiffness * mz)

    @cached_property
    def pitch_damping(self) -> float:
        """c_th, pitch damping on the pontoon's angular speed (N m s/rad)."""
        it = self.pitch_inertia + self.added_pitch_inertia
        if self.damping_model == 'per_unit_mass':
            return self.pitch_damping_ratio * it
        return 2.0 * self.pitch_damping_ratio * math.sqrt(self.pitch_stiffness * it)

    @cached_property
    def draft(self) -> float:
        """Unloaded equilibrium draft m / (rho B l) (m)."""
        return self.pontoon_mass / (self.water_density * self.pontoon_width * self.pontoon_length)

    @cached_property
    def centroid_in_pontoon(self) -> np.ndarray:
        """Centroid in pontoon frame k: ``(l/2, 0, centroid_height - hinge_height)`` (3,) m."""
        return np.array([0.5 * self.pontoon_length, 0.0, self.centroid_height - self.hinge_height])

    @property
    def keel_z_in_pontoon(self) -> float:
        """Keel line height in frame k, ``-hinge_height`` (m)."""
        return -self.hinge_height

    @property
    def deck_z_in_pontoon(self) -> float:
        """Deck line height in frame k, ``depth - hinge_height`` (m)."""
        return self.pontoon_depth - self.hinge_height

    @cached_property
    def J_kk(self) -> np.ndarray:
        """Pseudo-inertia of one pontoon in its own frame k (4, 4), kg and kg m^2.

        ``Jxx_c = I l^2/(l^2 + D^2)``, ``Jzz_c = I D^2/(l^2 + D^2)`` (box shape, scaled so
        that ``Jxx_c + Jzz_c = I``); ``Jyy_c = m B^2/12`` (plays no role in the plane).
        """
        l, D, B = self.pontoon_length, self.pontoon_depth, self.pontoon_width
        I = self.pitch_inertia
        J3c = np.diag([I * l * l / (l * l + D * D), self.pontoon_mass * B * B / 12.0,
                       I * D * D / (l * l + D * D)])
        return pseudo_inertia(self.pontoon_mass, self.centroid_in_pontoon, J3c)

    @cached_property
    def pinned_damping(self) -> float:
        """Damping (N s/m) of a pinned end's stiff spring: 20 % critical on one pontoon."""
        m = self.pontoon_mass + self.added_mass
        return 2.0 * 0.2 * math.sqrt(PINNED_STIFFNESS_N_M * m)

    def end_constants(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((k_left, c_left), (k_right, c_right)) in N/m and N s/m."""
        out = []
        for end in (self.left_end, self.right_end):
            if end.kind == 'pinned':
                out.append((end.stiffness_n_m, self.pinned_damping))
            else:
                out.append((end.stiffness_n_m, end.damping_n_s_m))
        return out[0], out[1]

    def describe(self) -> dict[str, float]:
        """Derived constants (SI) for summaries and metadata."""
        return {
            'bridge_length_m': self.bridge_length, 'draft_m': self.draft,
            'pitch_inertia_kg_m2': self.pitch_inertia, 'added_mass_kg': self.added_mass,
            'added_pitch_inertia_kg_m2': self.added_pitch_inertia,
            'heave_stiffness_n_m': self.heave_stiffness,
            'pitch_stiffness_n_m_rad': self.pitch_stiffness,
            'heave_damping_n_s_m': self.heave_damping,
            'pitch_damping_n_m_s_rad': self.pitch_damping,
        }
