"""From a bridge configuration to the database fields: mesh, solve, assemble.

:func:`database_fields` is what the ``hydro`` command runs; it returns every key of the
contract (:data:`.database.KEYS`) and a small report (raw symmetry/definiteness of
Capytaine's output, seconds per frequency).
"""

from __future__ import annotations

import math

import numpy as np

from floating_bridge_twin.core.errors import ConfigError
from floating_bridge_twin.analysis.bem.database import assemble, config_hash
from floating_bridge_twin.analysis.bem.hull import HullSpec
from floating_bridge_twin.analysis.bem.solve import Progress, RawHydro, solve_hull

__all__ = ['GRAVITY_M_S2', 'hull_spec', 'database_fields', 'fields_from_raw']

#: The twin's gravity (core.homogeneous.GRAVITY), m/s^2.
GRAVITY_M_S2 = 9.81


def hull_spec(model, panel_size_m: float) -> HullSpec:
    """The wetted hull of a ``BridgeModel`` at rest: N l x B x draft (m)."""
    if not (isinstance(panel_size_m, (int, float)) and math.isfinite(panel_size_m)
            and panel_size_m > 0):
        raise ConfigError(f'panel size = {panel_size_m!r} m: expected a finite length > 0')
    if panel_size_m > model.pontoon_length:
        raise ConfigError(f'panel size = {panel_size_m} m: larger than a pontoon '
                          f'(bridge.pontoon_length = {model.pontoon_length} m)')
    return HullSpec(int(model.pontoons), float(model.pontoon_length), float(model.pontoon_width),
                    float(model.draft), float(panel_size_m))


def fields_from_raw(model, spec: HullSpec, raw: RawHydro, depth_m: float) -> tuple[dict, dict]:
    """The contract's fields from Capytaine's raw output, and the report dict."""
    asm = assemble(raw.omega, raw.added_mass, raw.radiation_damping, raw.added_mass_inf)
    fields = {
        'omega': raw.omega, 'added_mass': asm.added_mass,
        'radiation_damping': asm.radiation_damping, 'added_mass_inf': asm.added_mass_inf,
        'depth_m': depth_m, 'rho_kg_m3': model.water_density, 'g_m_s2': GRAVITY_M_S2,
        'n_pontoons': spec.n_pontoons, 'pontoon_length_m': spec.pontoon_length_m,
        'pontoon_width_m': spec.pontoon_width_m, 'draft_m': spec.draft_m,
        'x_centres_m': spec.x_centres_twin, 'panel_size_m': spec.panel_size_m,
        'n_panels': raw.n_panels, 'config_hash': config_hash(model),
        'capytaine_version': raw.capytaine_version, 'repair': asm.repair,
    }
    report = {'raw': asm.raw, 'repair': asm.repair, 'n_panels': raw.n_panels,
              'seconds_per_frequency': float(np.mean(raw.seconds)),
              'seconds_total': float(np.sum(raw.seconds))}
    return fields, report


def database_fields(model, *, omega: np.ndarray, depth_m: float = math.inf,
                    panel_size_m: float = 0.7, progress: Progress | None = None
                    ) -> tuple[dict, dict]:
    """Run the BEM on ``model``'s hull and return ``(fields, report)``.

    ``omega`` (K,) rad/s; ``depth_m`` water depth m (inf: deep water);
    ``panel_size_m`` the target panel edge (m).
    """
    spec = hull_spec(model, panel_size_m)
    raw = solve_hull(spec, np.asarray(omega, dtype=float), depth_m=depth_m,
                     rho=float(model.water_density), g=GRAVITY_M_S2, progress=progress)
    return fields_from_raw(model, spec, raw, depth_m)
