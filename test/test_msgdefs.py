"""Tests of floating_bridge_twin.io.msgdefs: the bundled ROS 2 message definitions.

The definitions must parse with two independent parsers (rosbags and mcap_ros2),
decode with the readers' decoder (mcap_ros2's DecoderFactory, built from the text)
what rosbags and rclpy encode, and match rclpy's compiled type support: the same CDR
as rosbags' serializer byte for byte except in the alignment padding rclpy leaves
uninitialised.  The sample builders here (plain dicts, and rclpy messages from them)
are also used by test_recording.py.
"""

from __future__ import annotations

import array
import dataclasses
import importlib
import importlib.util
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from floating_bridge_twin.io.msgdefs import MSGDEFS, msgdef, normalize_type

REPO = Path(__file__).resolve().parent.parent
REQUIRED = (
    'std_msgs/msg/Float64', 'std_msgs/msg/Float64MultiArray', 'std_msgs/msg/Header',
    'geometry_msgs/msg/PointStamped', 'geometry_msgs/msg/PoseArray',
    'visualization_msgs/msg/MarkerArray', 'diagnostic_msgs/msg/DiagnosticArray',
    'rosgraph_msgs/msg/Clock', 'builtin_interfaces/msg/Time',
    'builtin_interfaces/msg/Duration',
)
ALL_TYPES = sorted(MSGDEFS)

# --------------------------------------------------------------------------- helpers
_INT_RANGES = {
    # byte stays below 128: rosbags packs byte as int8, mcap_ros2 as uint8
    'int8': 100, 'uint8': 200, 'byte': 100, 'char': 100, 'int16': 30000,
    'uint16': 60000, 'int32': 2**30, 'uint32': 2**31, 'int64': 2**40, 'uint64': 2**41,
}
_NP_DTYPES = {
    'bool': np.bool_, 'int8': np.int8, 'uint8': np.uint8, 'byte': np.uint8, 'char': np.uint8,
    'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32,
    'int64': np.int64, 'uint64': np.uint64, 'float32': np.float32, 'float64': np.float64,
}


def typesdict(msg_type: str) -> dict:
    """rosbags parse tree of the bundled definition (all embedded types)."""
    return get_types_from_msg(MSGDEFS[msg_type], msg_type)


def _base_value(typ: str, seed: int, name: str):
    if typ == 'bool':
        return seed % 2 == 1
    if typ == 'string':
        return f'{name}-{seed}'
    if typ == 'float32':
        return (seed % 64) * 0.25 - 3.0          # exactly representable in float32
    if typ == 'float64':
        return seed * 0.1 + 1e-3
    if typ in _INT_RANGES:
        return (seed * 7919) % _INT_RANGES[typ]
    raise AssertionError(f'unexpected base type {typ}')


def sample_message(msg_type: str, seed: int = 1, types: dict | None = None) -> dict:
    """A deterministic, non-default plain-dict message of ``msg_type``.

    Every field gets a value derived from ``seed`` (different seeds give different
    messages), every sequence gets 1 to 3 elements, so nested types are exercised.
    """
    types = types if types is not None else typesdict(msg_type)
    _, fields = types[msg_type]
    out = {}
    for i, (fname, desc) in enumerate(fields):
        out[fname] = _sample_field(desc, seed + 3 * i, fname, types)
    if msg_type == 'builtin_interfaces/msg/Time' or msg_type == 'builtin_interfaces/msg/Duration':
        out = {'sec': 1000 + seed % 5000, 'nanosec': (seed * 1_000_003) % 1_000_000_000}
    return out


def _sample_field(desc, seed: int, name: str, types: dict):
    kind, spec = desc
    if kind == Nodetype.BASE:
        return _base_value(spec[0], seed, name)
    if kind == Nodetype.NAME:
        return sample_message(spec, seed, types)
    inner, size = spec
    count = size if kind == Nodetype.ARRAY else (size if size else 1 + seed % 3)
    return [_sample_field(inner, seed + k, name, types) for k in range(count)]


def to_rosbags(typestore, msg_type: str, plain: dict):
    """Build the rosbags message object for a plain dict (for serialize_cdr)."""
    _, fields = typestore.fielddefs[msg_type]
    kwargs = {}
    for fname, desc in fields:
        kwargs[fname] = _to_rosbags_field(typestore, desc, plain[fname])
    return typestore.types[msg_type](**kwargs)


def _to_rosbags_field(typestore, desc, value):
    kind, spec = desc
    if kind == Nodetype.BASE:
        return value
    if kind == Nodetype.NAME:
        return to_rosbags(typestore, spec, value)
    inner, _ = spec
    if inner[0] == Nodetype.BASE and inner[1][0] != 'string':
        return np.array(value, dtype=_NP_DTYPES[inner[1][0]])
    return [_to_rosbags_field(typestore, inner, v) for v in value]


def rosbags_typestore(msg_type: str):
    store = get_typestore(Stores.EMPTY)
    store.register(typesdict(msg_type))
    return store


def to_plain(obj):
    """Decoded message (mcap_ros2 object, rosbags dataclass, rclpy msg) -> nested dicts."""
    if isinstance(obj, (np.generic,)):
        return obj.item()
    if isinstance(obj, (bool, int, float, str)) or obj is None:
        return obj
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return list(bytes(obj))
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (list, tuple, array.array)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if dataclasses.is_dataclass(obj):
        return {f.name: to_plain(getattr(obj, f.name))
                for f in dataclasses.fields(obj)
                if not f.name.startswith('__') and not f.name.isupper()}   # skip constants
    if hasattr(type(obj), 'get_fields_and_field_types'):       # rclpy message
        out = {}
        for k, typ in type(obj).get_fields_and_field_types().items():
            value = getattr(obj, k)
            out[k] = value[0] if typ == 'octet' else to_plain(value)   # byte is bytes(1)
        return out
    slots = getattr(type(obj), '__slots__', None)
    if slots:
        return {s: to_plain(getattr(obj, s)) for s in slots}
    raise TypeError(f'cannot convert {type(obj)!r} to plain data')


def shared_decoder(msg_type: str):
    """The decoder every project reader uses (mcap_ros2's DecoderFactory) for the text."""
    schema = Schema(id=1, name=msg_type, encoding='ros2msg', data=MSGDEFS[msg_type].encode())
    decode = DecoderFactory().decoder_for('cdr', schema)
    assert decode is not None
    return decode


def rosbags_cdr(msg_type: str, plain: dict) -> bytes:
    """CDR of a plain-dict message from rosbags' serializer (independent of rclpy)."""
    store = rosbags_typestore(msg_type)
    return bytes(store.serialize_cdr(to_rosbags(store, msg_type, plain), msg_type))


def to_rclpy(msg_type: str, plain: dict, types: dict | None = None):
    """The rclpy message object for a plain dict (for rclpy's serialize_message)."""
    types = types if types is not None else typesdict(msg_type)
    msg = _rclpy_class(msg_type)()
    for fname, desc in types[msg_type][1]:
        setattr(msg, fname, _to_rclpy_field(desc, plain[fname], types))
    return msg


def _to_rclpy_field(desc, value, types: dict):
    kind, spec = desc
    if kind == Nodetype.BASE:
        return bytes([value]) if spec[0] == 'byte' else value       # byte is bytes(1)
    if kind == Nodetype.NAME:
        return to_rclpy(spec, value, types)
    inner, _ = spec
    return [_to_rclpy_field(inner, v, types) for v in value]


def rclpy_cdr(msg_type: str, plain: dict) -> bytes:
    """CDR of a plain-dict message from rclpy's serialize_message (skips without rclpy)."""
    serialization = pytest.importorskip('rclpy.serialization')
    return serialization.serialize_message(to_rclpy(msg_type, plain))


def _rclpy_class(msg_type: str):
    pkg, _, name = msg_type.split('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError) as err:  # pragma: no cover - depends on install
        pytest.skip(f'rclpy message class {msg_type} not importable: {err}')


# --------------------------------------------------------------------------- tests
def test_required_types_present_and_keyed_by_full_name():
    """MSGDEFS holds every type the node publishes or records, keyed 'pkg/msg/Type'."""
    for name in REQUIRED:
        assert name in MSGDEFS, name
    for key, text in MSGDEFS.items():
        assert re.fullmatch(r'[a-z_]+/msg/[A-Za-z0-9]+', key), key
        assert isinstance(text, str) and text.strip()


def test_concatenated_layout_matches_rosbag2():
    """Dependencies follow rosbag2's layout: '\\n', 80 '=', 'MSG: pkg/Type', text; once each."""
    sep = '\n' + '=' * 80 + '\nMSG: '
    for key, text in MSGDEFS.items():
        headers = re.findall(r'^MSG: (\S+)$', text, flags=re.MULTILINE)
        assert len(headers) == len(set(headers)), f'{key}: duplicate dependency'
        assert text.count(sep) == len(headers), key
        assert all(re.fullmatch(r'[a-z_]+/[A-Za-z0-9]+', h) for h in headers), headers
        assert not text.startswith('MSG:'), key
    marker = MSGDEFS['visualization_msgs/msg/MarkerArray']
    for dep in ('visualization_msgs/Marker', 'std_msgs/Header', 'builtin_interfaces/Time',
                'builtin_interfaces/Duration', 'geometry_msgs/Pose', 'geometry_msgs/Point',
                'geometry_msgs/Quaternion', 'geometry_msgs/Vector3', 'std_msgs/ColorRGBA',
                'sensor_msgs/CompressedImage', 'visualization_msgs/UVCoordinate',
                'visualization_msgs/MeshFile'):
        assert f'\nMSG: {dep}\n' in marker, dep
    assert MSGDEFS['std_msgs/msg/Float64'].endswith('\nfloat64 data\n')
    assert '\nMSG: ' not in MSGDEFS['std_msgs/msg/Float64']


@pytest.mark.parametrize('msg_type', ALL_TYPES)
def test_definition_parses_with_rosbags(msg_type):
    """rosbags' msg parser accepts the text and finds the top type and all embedded ones."""
    types = typesdict(msg_type)
    assert msg_type in types
    for header in re.findall(r'^MSG: (\S+)$', MSGDEFS[msg_type], flags=re.MULTILINE):
        pkg, name = header.split('/')
        assert f'{pkg}/msg/{name}' in types, header


@pytest.mark.parametrize('msg_type', ALL_TYPES)
def test_round_trip_through_the_shared_decoder(msg_type):
    """A non-default message encoded by rosbags decodes unchanged with the decoder every
    project reader uses (mcap_ros2's DecoderFactory built from the bundled text)."""
    decode = shared_decoder(msg_type)
    for seed in (1, 2, 5):
        plain = sample_message(msg_type, seed)
        assert to_plain(decode(rosbags_cdr(msg_type, plain))) == plain


@pytest.mark.parametrize('msg_type', ALL_TYPES)
def test_rclpy_and_rosbags_agree_on_cdr(msg_type):
    """Two independent serializers (rclpy's compiled type support and rosbags from the
    bundled text) give the same CDR for the same message: byte for byte except in the
    alignment padding rclpy leaves uninitialised (each such byte proved to be padding)."""
    from cdr_helpers import assert_same_cdr
    cls = _rclpy_class(msg_type)
    store = rosbags_typestore(msg_type)
    plain = sample_message(msg_type, 3)
    ours = rclpy_cdr(msg_type, plain)
    theirs = rosbags_cdr(msg_type, plain)
    assert_same_cdr(theirs, ours, cls)
    assert to_plain(store.deserialize_cdr(ours, msg_type)) == plain


@pytest.mark.parametrize('msg_type', ALL_TYPES)
def test_definitions_match_compiled_rclpy_types(msg_type):
    """CDR from our definition is what rclpy's compiled type support reads and writes.

    Bytes are compared by length and decoded value, not byte for byte: Fast CDR leaves
    alignment padding uninitialised, so padding bytes differ between serializers.
    """
    pytest.importorskip('rclpy')
    serialization = pytest.importorskip('rclpy.serialization')
    cls = _rclpy_class(msg_type)
    decode = shared_decoder(msg_type)
    plain = sample_message(msg_type, 4)
    cdr = rosbags_cdr(msg_type, plain)
    msg = serialization.deserialize_message(cdr, cls)
    assert to_plain(msg) == plain
    assert to_plain(to_rclpy(msg_type, plain)) == plain
    theirs = serialization.serialize_message(msg)
    assert len(theirs) == len(cdr)
    assert theirs[:4] == cdr[:4] == b'\x00\x01\x00\x00'     # CDR little-endian header
    assert to_plain(decode(theirs)) == plain
    fields = typesdict(msg_type)[msg_type][1]
    assert [f for f, _ in fields] == list(cls.get_fields_and_field_types())


def test_generated_module_is_up_to_date():
    """msgdefs.py equals what scripts/gen_msgdefs.py produces from the installed .msg files."""
    script = REPO / 'scripts' / 'gen_msgdefs.py'
    spec = importlib.util.spec_from_file_location('gen_msgdefs', script)
    gen = importlib.util.module_from_spec(spec)
    sys.modules['gen_msgdefs'] = gen
    spec.loader.exec_module(gen)
    share_dirs = [d for d in gen.default_share_dirs() if (d / 'std_msgs' / 'msg').is_dir()]
    if not share_dirs:
        pytest.skip('no installed ROS 2 share/ directory with .msg files')
    assert gen.main(['--check', '--share-dir', str(share_dirs[0])]) == 0


def test_normalize_type_and_lookup_errors():
    """Short names are accepted; malformed or unknown names fail with the name in the message."""
    assert normalize_type('std_msgs/Float64') == 'std_msgs/msg/Float64'
    assert normalize_type('std_msgs/msg/Float64') == 'std_msgs/msg/Float64'
    assert msgdef('geometry_msgs/PoseArray') == MSGDEFS['geometry_msgs/msg/PoseArray']
    with pytest.raises(ValueError, match='Float64x/y/z'):
        normalize_type('Float64x/y/z')
    with pytest.raises(KeyError, match='nav_msgs/Odometry'):
        msgdef('nav_msgs/Odometry')
