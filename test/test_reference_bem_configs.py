"""The shipped BEM copies of the reference scenarios (issue 12, docs/validation.md).

``msg_config/reference_50t_bem.yaml`` and ``reference_135t_bem.yaml`` are the one-key
switch to ``hydro.model: bem`` that docs/validation.md recommends: they must differ from
the coefficient scenarios in nothing but the two hydro keys (so the page's comparison is
a comparison of water models) and the bridge's crossing-class thresholds under that water
(``crossing: {excess_ahead_m: [0.07, 0.10, 0.15]}``, docs/validation.md section 0c), and
their database must be the shipped one and fit the bridge. Building the bem model's memory-force realisation takes ~4 s and is covered by
the radiation tests; this check stays under 1 s by loading the database file alone.
"""

from pathlib import Path

import pytest

from floating_bridge_twin.core.config import load_yaml_mapping
from floating_bridge_twin.core.crossing_limits import ClassLimits
from floating_bridge_twin.core.hydro_db import check_matches, load_database
from floating_bridge_twin.core.model import BridgeModel

CFG = Path(__file__).resolve().parents[1] / 'msg_config'


@pytest.mark.parametrize('name', ['reference_50t', 'reference_135t'])
def test_bem_copy_differs_only_in_hydro_model_and_database(name):
    """The bem copy's YAML mapping equals the original's once hydro.model (bem) and
    hydro.database (hydro/reference_deep.npz) and the crossing section (the excess
    thresholds 7 / 10 / 15 cm, nothing else) are removed, so no other key was edited; the
    original loads as the coefficient model with the default crossing thresholds; the database path, taken from the copy's
    folder as the loader does, is the shipped file, and it passes the loader's checks and
    matches the scenario's bridge (pontoon count, length, width, draft, density)."""
    raw_o = load_yaml_mapping(CFG / f'{name}.yaml')
    raw_b = load_yaml_mapping(CFG / f'{name}_bem.yaml')
    assert raw_b['hydro'].pop('model') == 'bem'
    db_rel = raw_b['hydro'].pop('database')
    assert raw_b.pop('crossing') == {'excess_ahead_m': [0.07, 0.10, 0.15]}
    assert raw_b == raw_o
    orig = BridgeModel.from_yaml(CFG / f'{name}.yaml')
    assert orig.hydro_model == 'coefficients' and orig.hydro_database is None
    assert orig.crossing_limits == ClassLimits()
    db_path = (CFG / db_rel).resolve()
    assert db_path == (CFG / 'hydro' / 'reference_deep.npz').resolve()
    check_matches(load_database(db_path), orig)  # raises ConfigError on a mismatch
