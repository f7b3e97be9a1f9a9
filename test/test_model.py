"""Configuration contract: every key validated, errors name the key (BridgeModel, YAML)."""

import math
from pathlib import Path

import pytest
import yaml

from floating_bridge_twin.core.errors import BridgeTwinError, ConfigError
from floating_bridge_twin.core.model import BridgeModel, EndSupport

CONFIG = Path(__file__).resolve().parent.parent / 'msg_config'


def _write(tmp_path, data, name='c.yaml'):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return p


def test_reference_scenarios_load():
    """The shipped scenarios load and carry the source's reference values."""
    m = BridgeModel.from_yaml(CONFIG / 'reference_50t_coefficients.yaml')
    assert m.pontoons == 15 and m.pontoon_length == 6.7
    assert m.hinge_play == pytest.approx(0.01 * math.pi)
    assert m.added_mass_coefficient == 1.8 and m.added_pitch_inertia_coefficient == 0.28
    assert (m.heave_damping_ratio, m.pitch_damping_ratio) == (0.28, 0.40)
    assert m.vehicle_mass == 50000.0
    m135 = BridgeModel.from_yaml(CONFIG / 'reference_135t_coefficients.yaml')
    assert m135.vehicle_mass == 135000.0 and m135.vehicle_speed == 1.87
    assert m135.left_end == EndSupport('spring', 1.0e7, 2.0e5)


def test_round_trip_dict():
    """to_dict / from_dict round-trips a model with every kind of end support."""
    m = BridgeModel(pontoons=7, left_end='pinned', right_end={'stiffness': 3e5, 'damping': 10.0},
                    pontoon_pitch_inertia=12345.0, hinge_play=None)
    assert BridgeModel.from_dict(m.to_dict()) == m


def test_box_pitch_inertia_default():
    """pontoon_pitch_inertia null is the box formula m (l^2 + D^2) / 12."""
    m = BridgeModel(pontoon_mass=6000.0, pontoon_length=6.0, pontoon_depth=1.0,
                    centroid_height=0.5, hinge_height=1.0)
    assert m.pitch_inertia == pytest.approx(6000.0 * 37.0 / 12.0)


@pytest.mark.parametrize('section,key,value,needle', [
    ('bridge', 'pontoon_mass', -5.0, 'bridge.pontoon_mass'),
    ('bridge', 'pontoons', 0, 'bridge.pontoons'),
    ('bridge', 'pontoons', 2.5, 'bridge.pontoons'),
    ('bridge', 'pontoons', 10 ** 9, 'bridge.pontoons'),
    ('bridge', 'pontoon_length', 'long', 'bridge.pontoon_length'),
    ('bridge', 'hinge_height', 5.0, 'bridge.hinge_height'),
    ('bridge', 'hinge_play', -0.1, 'bridge.hinge_play'),
    ('bridge', 'left_end', 'glued', 'bridge.left_end'),
    ('bridge', 'right_end', {'stiffness': -1.0}, 'bridge.right_end.stiffness'),
    ('bridge', 'right_end', {'stifness': 1.0}, 'bridge.right_end'),
    ('water', 'density', float('nan'), 'water.density'),
    ('water', 'buoyancy', 'quadratic', 'water.buoyancy'),
    ('hydro', 'added_mass_coefficient', True, 'hydro.added_mass_coefficient'),
    ('vehicle', 'mass', -1.0, 'vehicle.mass'),
    ('vehicle', 'model', 'hovercraft', 'vehicle.model'),
    ('vehicle', 'speed', 1e6, 'vehicle.speed'),
    ('solver', 'dt', 0.0, 'solver.dt'),
    ('bridge', 'colour', 'red', 'bridge.colour'),
])
def test_bad_values_name_the_key(tmp_path, section, key, value, needle):
    """Negative mass, zero pontoons, unknown keys, wrong types: a ConfigError naming the key."""
    p = _write(tmp_path, {section: {key: value}})
    with pytest.raises(ConfigError) as info:
        BridgeModel.from_yaml(p)
    assert needle in str(info.value)
    assert isinstance(info.value, BridgeTwinError)


def test_bad_files(tmp_path):
    """Unknown section, malformed YAML, empty, non-mapping, missing, huge: clear ConfigErrors."""
    cases = {
        'sec.yaml': {'bridges': {'pontoons': 3}},
        'bad.yaml': 'bridge: {pontoons: [1, 2\n',
        'empty.yaml': '',
        'list.yaml': '- 1\n- 2\n',
        'tag.yaml': '!!python/object/apply:os.system ["echo hi"]\n',
    }
    for name, data in cases.items():
        with pytest.raises(ConfigError) as info:
            BridgeModel.from_yaml(_write(tmp_path, data, name))
        assert name in str(info.value)
    with pytest.raises(ConfigError, match='cannot read'):
        BridgeModel.from_yaml(tmp_path / 'missing.yaml')
    big = tmp_path / 'big.yaml'
    big.write_text('#' * (2 << 20))
    with pytest.raises(ConfigError, match='limit'):
        BridgeModel.from_yaml(big)


def test_exponent_strings_accepted(tmp_path):
    """YAML 1.1 reads 1.0e7 as a string; the loader accepts plain decimal literals."""
    p = _write(tmp_path, 'bridge:\n  left_end: {stiffness: 1.0e7, damping: 2e5}\n')
    assert BridgeModel.from_yaml(p).left_end.stiffness_n_m == 1.0e7
