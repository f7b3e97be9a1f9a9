#!/usr/bin/env python3
"""Generate ``floating_bridge_twin/io/msgdefs.py`` from the installed ROS 2 ``.msg`` files.

The ROS 2 Kilted wheels (``ros-std-msgs`` ...) ship the interface sources under
``<venv>/share/<pkg>/msg/<Type>.msg``.  This script concatenates them the way
rosbag2's ``LocalMessageDefinitionSource::get_full_text`` does (so the schemas
in our MCAP files are byte-identical to what ``ros2 bag record`` writes):

* the top-level ``.msg`` text, unchanged;
* then, depth first, for every dependency not yet emitted (dependencies of one
  message visited in sorted order, names as written in the field, relative
  names prefixed with the current package): ``"\\n"``, a line of 80 ``=``,
  ``MSG: pkg/Type`` and that message's text.

The generated module holds only string constants; it never reads the venv at
run time.  Usage::

    .venv/bin/python scripts/gen_msgdefs.py            # rewrite msgdefs.py
    .venv/bin/python scripts/gen_msgdefs.py --check    # exit 1 if out of date
    .venv/bin/python scripts/gen_msgdefs.py --share-dir /opt/ros/kilted/share
"""

from __future__ import annotations

import argparse
import importlib.metadata
import re
import sys
import sysconfig
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / 'floating_bridge_twin' / 'io' / 'msgdefs.py'

#: Top-level types exposed in MSGDEFS (dependencies are embedded in each text).
TYPES = (
    'builtin_interfaces/msg/Duration',
    'builtin_interfaces/msg/Time',
    'diagnostic_msgs/msg/DiagnosticArray',
    'diagnostic_msgs/msg/DiagnosticStatus',
    'diagnostic_msgs/msg/KeyValue',
    'geometry_msgs/msg/Point',
    'geometry_msgs/msg/PointStamped',
    'geometry_msgs/msg/Pose',
    'geometry_msgs/msg/PoseArray',
    'geometry_msgs/msg/PoseStamped',
    'geometry_msgs/msg/Quaternion',
    'geometry_msgs/msg/Vector3',
    'rosgraph_msgs/msg/Clock',
    'sensor_msgs/msg/Imu',
    'std_msgs/msg/ColorRGBA',
    'std_msgs/msg/Float64',
    'std_msgs/msg/Float64MultiArray',
    'std_msgs/msg/Header',
    'std_msgs/msg/MultiArrayDimension',
    'std_msgs/msg/MultiArrayLayout',
    'std_msgs/msg/String',
    'visualization_msgs/msg/Marker',
    'visualization_msgs/msg/MarkerArray',
)

#: Wheels whose versions are recorded in the generated header.
WHEELS = (
    'ros-builtin-interfaces',
    'ros-diagnostic-msgs',
    'ros-geometry-msgs',
    'ros-rosgraph-msgs',
    'ros-sensor-msgs',
    'ros-std-msgs',
    'ros-visualization-msgs',
)

# The regular expressions rosbag2 uses (local_message_definition_source.cpp).
PACKAGE_TYPENAME_RE = re.compile(r'^([a-zA-Z0-9_]+)(?:/[a-zA-Z0-9_]+)*/(?:msg/)?([a-zA-Z0-9_]+)$')
MSG_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8',
    'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string',
})
DELIMITER = '=' * 80 + '\n'


class GenerationError(Exception):
    """A .msg file could not be found or a type name is malformed."""


def default_share_dirs() -> list[Path]:
    """Candidate ``share`` directories of the running interpreter's environment."""
    candidates = [Path(sys.prefix) / 'share', Path(sysconfig.get_paths()['data']) / 'share']
    purelib = Path(sysconfig.get_paths()['purelib'])
    candidates.append(purelib.parent.parent.parent / 'share')
    seen: list[Path] = []
    for cand in candidates:
        if cand.is_dir() and cand not in seen:
            seen.append(cand)
    return seen


def split_type(name: str) -> tuple[str, str]:
    """``'std_msgs/msg/Header'`` or ``'std_msgs/Header'`` -> ``('std_msgs', 'Header')``."""
    match = PACKAGE_TYPENAME_RE.match(name)
    if match is None:
        raise GenerationError(f'type name {name!r} is not of the form pkg/msg/Type')
    return match.group(1), match.group(2)


def load_msg(name: str, share_dirs: list[Path]) -> tuple[str, str]:
    """Return (package, text) of the .msg file for ``name``, text exactly as on disk."""
    pkg, typ = split_type(name)
    for share in share_dirs:
        path = share / pkg / 'msg' / f'{typ}.msg'
        if path.is_file():
            return pkg, path.read_bytes().decode('utf-8')
    tried = ', '.join(str(s / pkg / 'msg' / f'{typ}.msg') for s in share_dirs)
    raise GenerationError(f'no .msg file for {name!r}; tried: {tried or "(no share dir)"}')


def dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a .msg text, sorted like rosbag2's std::set."""
    deps: set[str] = set()
    for match in MSG_FIELD_TYPE_RE.finditer(text):
        typ = match.group(1)
        if typ in PRIMITIVE_TYPES:
            continue
        deps.add(typ if '/' in typ else f'{package}/{typ}')
    return sorted(deps)


def full_text(root: str, share_dirs: list[Path]) -> str:
    """Concatenated ros2msg definition of ``root`` (rosbag2 layout)."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise GenerationError(f'recursion too deep resolving {root!r}')
        pkg, text = load_msg(name, share_dirs)
        result = text
        for dep in dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                result += '\n' + DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1)
        return result

    return append(root, 50)


def const_name(type_name: str) -> str:
    pkg, typ = split_type(type_name)
    snake = re.sub(r'(?<!^)(?=[A-Z])', '_', typ).upper()
    return f'{pkg.upper()}__{snake}'


def render(share_dirs: list[Path]) -> str:
    """The complete source of msgdefs.py."""
    versions = []
    for wheel in WHEELS:
        try:
            versions.append(f'{wheel}=={importlib.metadata.version(wheel)}')
        except importlib.metadata.PackageNotFoundError:
            versions.append(f'{wheel} (not installed)')
    lines = [
        '# Generated by scripts/gen_msgdefs.py from the .msg files of the installed ROS 2 Kilted',
        '# wheels; do not edit by hand.  Regenerate: .venv/bin/python scripts/gen_msgdefs.py',
        '# Wheels: ' + ', '.join(versions[:3]) + ',',
        '#         ' + ', '.join(versions[3:5]) + ',',
        '#         ' + ', '.join(versions[5:]) + '.',
        '"""ROS 2 message definitions (ros2msg, rosbag2 concatenated layout) for MCAP schemas.',
        '',
        'Each value is the text rosbag2 stores in an MCAP Schema record with encoding',
        '``ros2msg``: the top-level ``.msg`` text, then for every dependency a line of',
        "80 ``=``, ``MSG: pkg/Type`` and that type's ``.msg`` text.  Keys are full type",
        "names such as ``'std_msgs/msg/Float64'``.  No ROS install is read at run time.",
        '"""',
        '',
        'from __future__ import annotations',
        '',
        "__all__ = ['MSGDEFS', 'msgdef', 'normalize_type']",
        '',
    ]
    for name in TYPES:
        text = full_text(name, share_dirs)
        lines.append(f'{const_name(name)} = (')
        for piece in text.splitlines(keepends=True):
            lines.append(f'    {piece!r}')
        lines.append(')')
        lines.append('')
    lines.append('#: Full type name -> concatenated ros2msg definition text.')
    lines.append('MSGDEFS: dict[str, str] = {')
    for name in TYPES:
        lines.append(f'    {name!r}: {const_name(name)},')
    lines.append('}')
    lines.append('')
    lines.append('')
    lines.extend(HELPERS.splitlines())
    return '\n'.join(lines) + '\n'


HELPERS = '''\
def normalize_type(msg_type: str) -> str:
    """Return the full ``pkg/msg/Type`` form of ``pkg/Type`` or ``pkg/msg/Type``.

    Raises ValueError naming the value when it has neither form.
    """
    parts = msg_type.split('/') if isinstance(msg_type, str) else []
    if len(parts) == 2 and all(parts):
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3 and parts[1] == 'msg' and parts[0] and parts[2]:
        return msg_type
    raise ValueError(f'message type {msg_type!r} is not of the form pkg/msg/Type')


def msgdef(msg_type: str) -> str:
    """Definition text for ``msg_type`` (``pkg/msg/Type`` or ``pkg/Type``).

    Raises KeyError naming the type and the known types when it is not bundled.
    """
    full = normalize_type(msg_type)
    try:
        return MSGDEFS[full]
    except KeyError:
        known = ', '.join(sorted(MSGDEFS))
        raise KeyError(
            f'no bundled message definition for {msg_type!r}; known: {known}') from None'''


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--share-dir', action='append', type=Path,
                        help='a share/ directory holding <pkg>/msg/*.msg (repeatable)')
    parser.add_argument('--check', action='store_true',
                        help='do not write; exit 1 if msgdefs.py differs from the generated text')
    parser.add_argument('--output', type=Path, default=OUT)
    args = parser.parse_args(argv)
    share_dirs = args.share_dir or default_share_dirs()
    try:
        source = render(share_dirs)
    except GenerationError as err:
        print(f'gen_msgdefs: {err}', file=sys.stderr)
        return 2
    if args.check:
        current = args.output.read_text(encoding='utf-8') if args.output.exists() else ''
        if current != source:
            print(f'gen_msgdefs: {args.output} is out of date; rerun scripts/gen_msgdefs.py',
                  file=sys.stderr)
            return 1
        print(f'gen_msgdefs: {args.output} is up to date')
        return 0
    args.output.write_text(source, encoding='utf-8')
    print(f'gen_msgdefs: wrote {len(TYPES)} definitions to {args.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
