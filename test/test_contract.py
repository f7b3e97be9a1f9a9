"""The topic contract (io/contract.py) is the one place: topics.yaml, the README table, the
node's real publishers and subscriptions, the player, and the parameter files agree with it."""

import ast
import os
import re
from pathlib import Path

import pytest
from proc_helpers import ros_domain
import yaml

from floating_bridge_twin.io import contract
from floating_bridge_twin.runtime.params import PARAMS

ROOT = Path(__file__).resolve().parent.parent


def test_topics_yaml_is_the_generated_contract():
    """msg_config/topics.yaml is exactly what ``python -m floating_bridge_twin.io.contract
    --yaml`` prints, and as YAML it gives every topic's type, frame, QoS and depth."""
    text = (ROOT / 'msg_config' / 'topics.yaml').read_text()
    assert text == contract.topics_yaml()
    data = yaml.safe_load(text)
    assert data['frame_id'] == contract.FRAME_ID == 'bridge'
    assert data['input_depth_default'] == contract.INPUT_DEPTH == 1000
    got = {**data['inputs'], **data['outputs']}
    assert set(got) == set(contract.TOPICS)
    for name, t in contract.TOPICS.items():
        assert got[name]['type'] == t.type and got[name]['frame_id'] == t.frame_id
        assert got[name]['qos'] == {'reliability': t.qos.reliability,
                                    'durability': t.qos.durability,
                                    'history': t.qos.history, 'depth': t.qos.depth}


def test_readme_topic_table_is_the_generated_contract():
    """The README's topic table (between its markers) is contract.readme_table()."""
    text = (ROOT / 'README.md').read_text()
    m = re.search(r'<!-- topic table: generated -->\n(.*?)<!-- end of topic table -->', text,
                  re.S)
    assert m, 'README has no generated topic table'
    assert m.group(1) == contract.readme_table()


def test_readme_service_table_is_the_generated_contract():
    """The README's service table (between its markers) is contract.services_table(), and
    topics.yaml lists the same services."""
    text = (ROOT / 'README.md').read_text()
    m = re.search(r'<!-- service table: generated -->\n(.*?)<!-- end of service table -->',
                  text, re.S)
    assert m, 'README has no generated service table'
    assert m.group(1) == contract.services_table()
    data = yaml.safe_load((ROOT / 'msg_config' / 'topics.yaml').read_text())
    assert {k: v['type'] for k, v in data['services'].items()} == \
        {v.name: v.type for v in contract.SERVICES}


def test_parameter_file_and_readme_name_every_parameter():
    """msg_config/twin_params.yaml sets every parameter but config (read-only start-up
    choice) with the default of runtime/params.py (vehicle_mass: the bundled scenario's
    50 t); the README's parameter table lists every parameter."""
    p = yaml.safe_load((ROOT / 'msg_config' / 'twin_params.yaml').read_text())
    p = p['twin']['ros__parameters']
    want = {x.name: x.default for x in PARAMS if x.name != 'config'}
    want['vehicle_mass'] = 50_000.0
    # the sensors section is the pontoon-sensor layout (test_sensors.py checks it)
    assert {k: v for k, v in p.items() if k not in ('use_sim_time', 'sensors')} == want
    readme = (ROOT / 'README.md').read_text()
    rows = set(re.findall(r'^\| `(\w+)` \|', readme, re.M))
    assert {x.name for x in PARAMS} | {'use_sim_time'} <= rows


def test_no_other_module_spells_the_contract():
    """Topic names and the frame name appear as string literals (docstrings aside) only in
    io/contract.py: the node, player, conversions, guard and demo import them. Not yet
    checked: viz/ (replay and plots match recorded topics by name) and core/ (where
    'bridge' is the scenario YAML's section, not the frame)."""
    names = set(contract.TOPICS) | {contract.FRAME_ID}
    offenders = []
    for f in (ROOT / 'floating_bridge_twin').rglob('*.py'):
        rel = f.relative_to(ROOT / 'floating_bridge_twin')
        if rel.parts[0] in ('viz', 'core') or rel.name == 'contract.py':
            continue
        tree = ast.parse(f.read_text())
        docs = {id(n.body[0].value) for n in ast.walk(tree)
                if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef))
                and n.body and isinstance(n.body[0], ast.Expr)}
        offenders += [f'{rel}:{n.lineno}: {n.value!r}' for n in ast.walk(tree)
                      if isinstance(n, ast.Constant) and isinstance(n.value, str)
                      and id(n) not in docs and (n.value in names or n.value.lstrip('/') in names)]
    assert not offenders, offenders


#: Where the node's published key/values are built: (module under the package, function
#: name) -> what they go into (a diagnostics task of contract.DIAGNOSTICS_KEYS, or
#: 'warning' for contract.WARNING_KEYS).
KEY_BUILDERS = {
    ('runtime/health.py', 'node_health'): 'node health',
    ('runtime/recording_sink.py', 'health_values'): 'node health',
    ('runtime/sensor_fusion.py', 'health'): 'node health',
    ('runtime/twin.py', 'reset'): 'reset',
    ('runtime/twin.py', '_on_numerical_error'): 'numerical health',
    ('runtime/sensor_fusion.py', '_report'): 'sensor fusion',
    ('ros/convert.py', 'wave_warning_msg'): 'warning',
    ('ros/convert.py', 'mark_stale'): 'warning',
    ('runtime/crossing_monitor.py', '_class_keys'): 'warning',
    ('runtime/advisor.py', 'keys'): 'warning',
    ('runtime/convoy_advice.py', 'keys'): 'warning',
    ('runtime/sensor_fusion.py', 'warning_keys'): 'warning',
}


def _pattern(node) -> str | None:
    """A key as text: a string literal as it is, an f-string with ``<>`` for each field."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        return ''.join(v.value if isinstance(v, ast.Constant) else '<>' for v in node.values)
    return None


def _keys_built(fn) -> set:
    """The keys a function builds: the first item of each (key, value) pair, the keys of
    its dict literals, ``_kv(key, ...)`` and ``KeyValue(key=...)``; tuples compared
    against (``x in ('a', 'b')``) are not pairs."""
    skip = {id(n) for c in ast.walk(fn) if isinstance(c, ast.Compare)
            for sub in c.comparators for n in ast.walk(sub)}
    out = set()
    for n in ast.walk(fn):
        if id(n) in skip:
            continue
        if isinstance(n, ast.Tuple) and len(n.elts) == 2:
            out.add(_pattern(n.elts[0]))
        elif isinstance(n, ast.Dict):
            out.update(_pattern(k) for k in n.keys if k is not None)
        elif isinstance(n, ast.Call):
            name = getattr(n.func, 'id', getattr(n.func, 'attr', ''))
            if name == '_kv' and n.args:
                out.add(_pattern(n.args[0]))
            out.update(_pattern(k.value) for k in n.keywords
                       if name == 'KeyValue' and k.arg == 'key')
    return out - {None}


def _function(rel: str, name: str):
    tree = ast.parse((ROOT / 'floating_bridge_twin' / rel).read_text())
    fns = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == name]
    assert len(fns) == 1, f'{rel}: {len(fns)} functions named {name}'
    return fns[0]


def _norm(keys) -> set:
    return {re.sub(r'<[^>]*>', '<>', k) for k in keys}


def test_published_keys_are_the_contract_keys():
    """The keys the node's publishing code builds (statically: every (key, value) pair,
    dict key and KeyValue of the builders in KEY_BUILDERS) are exactly, per diagnostics
    task and for the wave warning, contract.DIAGNOSTICS_KEYS / WARNING_KEYS: a key added
    to the code but not the contract fails here (``sensor_forecast_water`` did), and so
    does a contract key no code builds any more."""
    built = {}
    for (rel, name), target in KEY_BUILDERS.items():
        built.setdefault(target, set()).update(_keys_built(_function(rel, name)))
    want = {**{k: _norm(v) for k, v in contract.DIAGNOSTICS_KEYS.items()},
            'warning': _norm(contract.WARNING_KEYS)}
    for target in want:
        assert built[target] == want[target], (
            f'{target}: built, not in the contract: {sorted(built[target] - want[target])}; '
            f'in the contract, not built: {sorted(want[target] - built[target])}')
    assert len(want['node health']) > 40 and len(want['warning']) > 40


def test_every_status_task_is_in_the_contract():
    """Every Status the twin builds (``Status('<task>', ...)`` anywhere in runtime/) has
    its task in contract.DIAGNOSTICS_KEYS and a builder in KEY_BUILDERS, so a new status
    cannot publish keys the contract test does not see."""
    tasks = set()
    for f in (ROOT / 'floating_bridge_twin' / 'runtime').rglob('*.py'):
        for n in ast.walk(ast.parse(f.read_text())):
            if isinstance(n, ast.Call) and getattr(n.func, 'id', '') == 'Status' and n.args:
                tasks.add(_pattern(n.args[0]))
    assert tasks == set(contract.DIAGNOSTICS_KEYS) == \
        {t for t in KEY_BUILDERS.values() if t != 'warning'}, tasks


def test_topic_meanings_name_every_key_marker_namespace_and_layout_dim():
    """The diagnostics and wave-warning meanings (so topics.yaml and the README table)
    name every contract key in backticks, the markers' meaning every namespace the
    conversion (ros/convert.py) gives a marker, and each Float64MultiArray output's
    meaning the layout dimension label the conversion gives it."""
    for topic, keys in ((contract.TOPIC_DIAG,
                         {k for v in contract.DIAGNOSTICS_KEYS.values() for k in v}),
                        (contract.TOPIC_WARNING, set(contract.WARNING_KEYS))):
        text = contract.TOPICS[topic].meaning
        missing = sorted(k for k in keys if f'`{k}`' not in text)
        assert not missing, f'{topic} meaning lacks {missing}'
    tree = ast.parse((ROOT / 'floating_bridge_twin' / 'ros' / 'convert.py').read_text())
    ns = {k.value.value for n in ast.walk(tree) if isinstance(n, ast.Call)
          and getattr(n.func, 'id', '') == 'Marker' for k in n.keywords if k.arg == 'ns'}
    assert ns == set(contract.MARKER_NAMESPACES), ns
    text = contract.TOPICS[contract.TOPIC_MARKERS].meaning
    assert all(f"'{n}'" in text for n in contract.MARKER_NAMESPACES), text

    # the layout dimension labels of the Float64MultiArray outputs
    labels = {n.args[1].value for n in ast.walk(tree) if isinstance(n, ast.Call)
              and getattr(n.func, 'id', '') == 'float64_multiarray_cdr' and len(n.args) > 1}
    labels |= {k.value.value for n in ast.walk(tree) if isinstance(n, ast.Call)
               and getattr(n.func, 'id', '') == 'MultiArrayDimension' for k in n.keywords
               if k.arg == 'label'}
    assert labels == set(contract.LAYOUT_DIMS.values()), labels
    arrays = {t.name for t in contract.OUTPUTS if t.type.endswith('/Float64MultiArray')}
    assert set(contract.LAYOUT_DIMS) == arrays
    for topic, label in contract.LAYOUT_DIMS.items():
        assert f"dim '{label}'" in contract.TOPICS[topic].meaning, topic


rclpy = pytest.importorskip('rclpy')


def test_node_endpoints_use_the_contract_qos():
    """A running TwinNode's publishers and input subscriptions have exactly the contract's
    type, reliability, durability and depth (inputs: input_depth)."""
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from floating_bridge_twin.ros.node import TwinNode
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain())
    node = None
    try:
        node = TwinNode(context=ctx, parameter_overrides=[
            Parameter('advice_process', value=False), Parameter('input_depth', value=321)])
        rel = {'reliable': ReliabilityPolicy.RELIABLE,
               'best_effort': ReliabilityPolicy.BEST_EFFORT}
        dur = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}
        # the graph (discovery) gives type, reliability and durability; the depth, which
        # discovery does not carry, comes from the endpoint objects
        subs = {s.topic_name: s for s in node.subscriptions}
        for t in contract.OUTPUTS:
            infos = [i for i in node.get_publishers_info_by_topic('/' + t.name)
                     if i.node_name == 'twin']
            assert len(infos) == 1 and infos[0].topic_type == t.type, t.name
            q = infos[0].qos_profile
            assert (q.reliability, q.durability) == (rel[t.qos.reliability],
                                                     dur[t.qos.durability]), t.name
            assert node.pubs[t.name].qos_profile.depth == t.qos.depth
        for name in contract.VEHICLE_INPUTS:
            infos = [i for i in node.get_subscriptions_info_by_topic('/' + name)
                     if i.node_name == 'twin']
            assert len(infos) == 1 and infos[0].topic_type == contract.TOPIC_TYPES[name]
            q = infos[0].qos_profile
            assert (q.reliability, q.durability) == (ReliabilityPolicy.RELIABLE,
                                                     DurabilityPolicy.VOLATILE), name
            assert subs['/' + name].qos_profile.depth == 321
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=ctx)
