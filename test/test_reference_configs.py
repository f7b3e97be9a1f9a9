"""The bundled reference scenarios and their coefficient-model twins (issue 12,
docs/validation.md section 0).

``msg_config/reference_50t.yaml`` and ``reference_135t.yaml`` default to ``hydro.model:
bem`` with the shipped deep-water database (the model measured closer to the source);
``reference_50t_coefficients.yaml`` and ``reference_135t_coefficients.yaml`` are the
one-key switch back to the source's coefficient model. They must differ in nothing but
the two hydro keys (so the page's comparison is a comparison of water models), and the
database must be the shipped one and fit the bridge. Building the bem model's
memory-force realisation takes ~4 s and is covered by the radiation tests; this check
stays under 1 s by loading the database file alone.
"""

from pathlib import Path

import pytest

from floating_bridge_twin.core.config import load_yaml_mapping
from floating_bridge_twin.core.crossing_limits import ClassLimits
from floating_bridge_twin.core.hydro_db import check_matches, load_database
from floating_bridge_twin.core.model import BridgeModel

CFG = Path(__file__).resolve().parents[1] / 'msg_config'


@pytest.mark.parametrize('name', ['reference_50t', 'reference_135t'])
def test_default_is_bem_and_the_coefficient_copy_differs_only_in_hydro_model(name):
    """The default scenario's YAML mapping equals the coefficient copy's once hydro.model
    (bem) and hydro.database (hydro/reference_deep.npz) are removed, and the default's
    crossing section (the bem bridge's class thresholds, caution 7 cm of dynamic excess;
    README "Crossing classes") with them, so no other key was edited; the copy keeps the
    default class limits; the copy loads as the coefficient model; the database path, taken from the
    default's folder as the loader does, is the shipped file, and it passes the loader's
    checks and matches the scenario's bridge (pontoon count, length, width, draft,
    density)."""
    raw_b = load_yaml_mapping(CFG / f'{name}.yaml')
    raw_c = load_yaml_mapping(CFG / f'{name}_coefficients.yaml')
    assert raw_b['hydro'].pop('model') == 'bem'
    db_rel = raw_b['hydro'].pop('database')
    assert raw_b.pop('crossing') == {'excess_ahead_m': [0.07, 0.10, 0.15]}
    assert 'crossing' not in raw_c
    assert raw_b == raw_c
    coef = BridgeModel.from_yaml(CFG / f'{name}_coefficients.yaml')
    assert coef.hydro_model == 'coefficients' and coef.hydro_database is None
    assert coef.crossing_limits == ClassLimits()
    db_path = (CFG / db_rel).resolve()
    assert db_path == (CFG / 'hydro' / 'reference_deep.npz').resolve()
    check_matches(load_database(db_path), coef)  # raises ConfigError on a mismatch
