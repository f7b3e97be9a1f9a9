"""Fuzz tests (hypothesis, bounded): hostile MCAP and YAML give only the project's errors.

MCAP: the bundled vehicle bags and a file written by :class:`McapRecorder`, mutated by
bit flips, truncation, inserted garbage and overwritten ranges, go through
``bag_input.read_vehicle_bag``, ``mcap_read.read_messages`` and ``recover.recover``
(with and without ``--out``).  Each may succeed (a mutation in a payload can still
decode) or raise BagError; any other exception fails the test, as does an example that
takes longer than the hypothesis deadline.  Memory: the process's peak RSS may not grow
by more than 300 MB over all examples, and records claiming huge lengths are refused
with a small tracemalloc peak.

YAML: random text, random nested structures, mutations of the reference scenario
(a value replaced by a random value of any type), huge N and deep nesting go through
``BridgeModel.from_yaml`` (the only YAML path in Python: the node's ``config``
parameter; ``--params-file`` is parsed by rcl in C): success or ConfigError only.

Every test is bounded by ``max_examples`` and ``deadline`` so the file runs in well
under 30 s; ``derandomize`` makes CI runs reproducible.
"""

import resource
import struct
import tempfile
import tracemalloc
from pathlib import Path

import pytest
import yaml

hypothesis = pytest.importorskip('hypothesis')
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from floating_bridge_twin.io.bag_input import read_vehicle_bag  # noqa: E402
from floating_bridge_twin.core.errors import BagError, ConfigError  # noqa: E402
from floating_bridge_twin.core.model import BridgeModel  # noqa: E402
from floating_bridge_twin.io.mcap_read import read_messages  # noqa: E402
from floating_bridge_twin.io.recorder import McapRecorder  # noqa: E402
from floating_bridge_twin.io.recover import recover  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BAGS = ROOT / 'bags'
REFERENCE = ROOT / 'msg_config' / 'reference_50t_coefficients.yaml'
_CHECKS = [HealthCheck.too_slow, HealthCheck.data_too_large]
FUZZ = settings(max_examples=150, deadline=3000, derandomize=True, database=None,
                suppress_health_check=_CHECKS)
FUZZ_MCAP = settings(max_examples=300, deadline=3000, derandomize=True, database=None,
                     suppress_health_check=_CHECKS)

_WORK = Path(tempfile.mkdtemp(prefix='fuzz_'))


def _recorder_file() -> bytes:
    """A small finished recording with two topics and four chunks (rclpy-serialised)."""
    from geometry_msgs.msg import PointStamped
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    path = _WORK / 'recorder_src.mcap'
    if not path.exists():
        with McapRecorder(path, chunk_size=512) as rec:
            rec.register('/bridge/advised_speed', 'std_msgs/msg/Float64')
            rec.register('/vehicle/position', 'geometry_msgs/msg/PointStamped')
            for i in range(60):
                t = 1_000_000_000 + i * 10_000_000
                rec.write('/bridge/advised_speed', serialize_message(Float64(data=3.0 + i)),
                          log_time_ns=t)
                pos = PointStamped()
                pos.header.stamp.sec, pos.header.stamp.nanosec = 1, i * 10_000_000
                pos.header.frame_id = 'bridge'
                pos.point.x = 0.5 * i
                rec.write('/vehicle/position', serialize_message(pos), log_time_ns=t)
    return path.read_bytes()


SOURCES = {
    'bag_15ms': (BAGS / 'crossing_50t_15ms.mcap').read_bytes(),
    'bag_10ms': (BAGS / 'crossing_50t_10ms.mcap').read_bytes(),
    'recorder': _recorder_file(),
}


@st.composite
def mutated_mcap(draw):
    """(source name, mutated bytes): 1-4 of bit flip / truncate / insert / overwrite."""
    name = draw(st.sampled_from(sorted(SOURCES)))
    data = bytearray(SOURCES[name])
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(['flip', 'truncate', 'insert', 'overwrite']))
        n = len(data)
        if n == 0:
            break
        pos = draw(st.integers(0, n - 1))
        if kind == 'flip':
            for _ in range(draw(st.integers(1, 8))):
                p = (pos + draw(st.integers(0, 64))) % n
                data[p] ^= 1 << draw(st.integers(0, 7))
        elif kind == 'truncate':
            del data[pos:]
        elif kind == 'insert':
            data[pos:pos] = draw(st.binary(min_size=1, max_size=64))
        else:
            junk = draw(st.binary(min_size=1, max_size=64))
            data[pos:pos + len(junk)] = junk
    return name, bytes(data)


def _write(data: bytes, name: str = 'mutated.mcap') -> Path:
    path = _WORK / name
    path.write_bytes(data)
    return path


def _only_bag_error(fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except BagError:
        return None


def _status_kb(key: str) -> int:
    """A ``kB`` field of /proc/self/status (VmRSS, VmHWM)."""
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith(key + ':'):
                return int(line.split()[1])
    raise KeyError(key)


@pytest.fixture(scope='module')
def rss_mark():
    """What the memory test measures from: (reader of the peak RSS in kB, baseline kB).

    On Linux the kernel's peak mark (VmHWM) is reset to the current RSS here, just before
    the mutated-MCAP examples, so the peak read afterwards is theirs alone, whatever other
    tests ran before in this process (under xdist a worker runs many; a peak left by one of
    them hid the examples' own and its growth, counted from import time, failed the limit
    at 365 MB). Elsewhere: the process's lifetime peak (ru_maxrss), from now. The fixture
    groups this file's users on one xdist worker (conftest.py), in file order."""
    try:
        with open('/proc/self/clear_refs', 'w') as f:
            f.write('5')
        return (lambda: _status_kb('VmHWM')), _status_kb('VmRSS')
    except OSError:
        peak = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # noqa: E731
        return peak, peak()


@FUZZ_MCAP
@given(mutated_mcap())
def test_mutated_mcap_through_every_reader_raises_only_bag_error(rss_mark, case):
    """Mutated bundled bags and recorder files: read_vehicle_bag, read_messages (list)
    and recover (summary only, then rewriting) return or raise BagError, nothing else,
    within the deadline; a recovered rewrite is itself a finished file that
    read_messages reads in full with the counts recover reported."""
    _name, data = case
    path = _write(data)
    _only_bag_error(read_vehicle_bag, path)
    _only_bag_error(lambda p: list(read_messages(p)), path)
    _only_bag_error(recover, path)
    out = _WORK / 'recovered.mcap'
    s = _only_bag_error(recover, path, out, overwrite=True)
    if s is not None:
        counts = {}
        for m in read_messages(out, allow_truncated=False):
            counts[m.topic] = counts.get(m.topic, 0) + 1
        assert counts == s.counts


def test_fuzz_memory_stayed_bounded(rss_mark):
    """After the mutated-MCAP examples (this test runs after them, on the same worker),
    the process's peak RSS since just before them (``rss_mark``) is less than 300 MB
    above the RSS it had then: no mutated length field made a reader allocate what the
    file claims."""
    peak_kb, base_kb = rss_mark
    grown_mb = (peak_kb() - base_kb) / 1024
    assert grown_mb < 300, grown_mb


def _record(opcode: int, body: bytes) -> bytes:
    return bytes([opcode]) + struct.pack('<Q', len(body)) + body


@pytest.mark.parametrize('claim', [2**31, 2**40, 2**63 - 1])
def test_records_claiming_huge_lengths_are_refused_with_little_memory(claim):
    """An MCAP whose Header is followed by a record (and, separately, a Chunk) claiming
    `claim` bytes: every reader raises BagError or reports truncation, with a
    tracemalloc peak under 20 MB (the claimed length is never allocated)."""
    magic = b'\x89MCAP0\r\n'
    header = _record(0x01, struct.pack('<I', 4) + b'ros2' + struct.pack('<I', 1) + b'x')
    huge_record = bytes([0x03]) + struct.pack('<Q', claim) + b'\x00' * 32
    chunk_body = (struct.pack('<QQQ', 0, 10, claim) + struct.pack('<I', 0)
                  + struct.pack('<I', 4) + b'zstd' + struct.pack('<Q', claim) + b'\x00' * 16)
    for i, tail in enumerate((huge_record, _record(0x06, chunk_body))):
        path = _write(magic + header + tail, f'huge{i}.mcap')
        tracemalloc.start()
        try:
            _only_bag_error(read_vehicle_bag, path)
            _only_bag_error(lambda p: list(read_messages(p)), path)
            s = _only_bag_error(recover, path)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert s is None or s.message_count == 0
        assert peak < 20 * 2**20, peak


# ------------------------------------------------------------------------------ YAML
_REF = yaml.safe_load(REFERENCE.read_text())
_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**30, 10**30),
                     st.floats(allow_nan=True, allow_infinity=True),
                     st.text(max_size=20))
_nested = st.recursive(_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=10), inner, max_size=5)),
    max_leaves=30)


def _from_yaml_text(text: str):
    path = _WORK / 'fuzz.yaml'
    path.write_text(text, encoding='utf-8')
    try:
        return BridgeModel.from_yaml(path)
    except ConfigError:
        return None


@FUZZ
@given(st.text(max_size=400))
def test_random_text_as_scenario_gives_only_config_error(text):
    """Any text as a scenario file: a model or ConfigError, nothing else."""
    _from_yaml_text(text)


@FUZZ
@given(_nested)
def test_random_structures_as_scenario_give_only_config_error(data):
    """Any nested YAML structure (safe_dump of random dicts/lists/scalars, including
    NaN, inf and 10**30): a model or ConfigError, nothing else."""
    _from_yaml_text(yaml.safe_dump(data))


@FUZZ
@given(st.sampled_from(sorted((s, k) for s, body in _REF.items() for k in body)), _nested)
def test_reference_scenario_with_one_value_replaced_gives_only_config_error(where, value):
    """The reference scenario with one key's value replaced by a random value of any
    type: a valid model (then every number in it is finite) or ConfigError."""
    section, key = where
    data = {s: dict(body) for s, body in _REF.items()}
    data[section][key] = value
    model = _from_yaml_text(yaml.safe_dump(data))
    if model is not None:
        assert model.pontoons >= 1 and model.dt > 0


@pytest.mark.parametrize('text', [
    'bridge: {pontoons: 1000000000}\n',
    'bridge: {pontoons: 1.0e300}\n',
    '[' * 100_000 + ']' * 100_000,
    'a: ' + '{b: ' * 5000 + '1' + '}' * 5000,
    '&a [*a, *a, *a]',
    'a: &x [1, 2]\nb: &y [*x, *x, *x, *x, *x, *x, *x, *x, *x]\nc: [*y, *y, *y, *y, *y, *y]\n',
    'bridge: !!python/object/apply:os.system ["true"]\n',
    '\x00\x01\x02',
])
def test_hostile_yaml_gives_config_error(text):
    """Huge N (over model.MAX_PONTOONS), 100 000-deep brackets, 5000-deep mappings, a
    self-referencing alias, an alias expansion bomb, a python object tag and control
    bytes: ConfigError each (the reference model needs bridge/water/... sections, so
    none of these is a valid scenario)."""
    with pytest.raises(ConfigError):
        BridgeModel.from_yaml(_write(text.encode('utf-8', 'surrogatepass'), 'hostile.yaml'))


def test_oversized_yaml_is_refused_before_parsing():
    """A 2 MB scenario file is refused by size (ConfigError naming the limit), not
    parsed."""
    with pytest.raises(ConfigError, match='limit'):
        BridgeModel.from_yaml(_write(b'# ' + b'x' * (2 << 20) + b'\n', 'big.yaml'))


def test_reference_scenario_with_huge_n_is_refused_by_the_stated_limit():
    """The reference scenario with pontoons = MAX_PONTOONS + 1 (and 10**9): ConfigError
    naming 'pontoons' and the limit, before anything of size N is allocated; with
    pontoons = MAX_PONTOONS it is accepted (so the limit, not the data, refused it)."""
    from floating_bridge_twin.core.model import MAX_PONTOONS
    for n in (MAX_PONTOONS + 1, 10**9):
        data = {s: dict(body) for s, body in _REF.items()}
        data['bridge']['pontoons'] = n
        with pytest.raises(ConfigError, match='pontoons') as info:
            BridgeModel.from_yaml(_write(yaml.safe_dump(data).encode(), 'huge_n.yaml'))
        assert str(MAX_PONTOONS) in str(info.value)
    data = {s: dict(body) for s, body in _REF.items()}
    data['bridge']['pontoons'] = MAX_PONTOONS
    assert BridgeModel.from_yaml(_write(yaml.safe_dump(data).encode(),
                                        'max_n.yaml')).pontoons == MAX_PONTOONS
