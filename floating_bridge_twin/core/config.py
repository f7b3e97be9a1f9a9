"""Safe loading of YAML configuration files (scenarios, parameter files).

YAML is parsed with ``yaml.safe_load`` only (no object construction), files
larger than :data:`MAX_CONFIG_BYTES` are refused, and every failure is a
:class:`~floating_bridge_twin.core.errors.ConfigError` naming the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from floating_bridge_twin.core.errors import ConfigError

__all__ = ['MAX_CONFIG_BYTES', 'load_yaml_mapping', 'config_dir']

#: Largest configuration file accepted (bytes).
MAX_CONFIG_BYTES = 1 << 20


def config_dir() -> Path:
    """The ``msg_config`` directory: the source tree's, else the installed ``share/`` copy.

    A checkout (editable install, ``PYTHONPATH``) has it beside the package. ``pip
    install`` and ``colcon build`` put setup.py's data_files in
    ``<prefix>/share/floating_bridge_twin/`` and the package in
    ``<prefix>/lib/pythonX.Y/site-packages/`` (``<prefix>/Lib/site-packages/`` on
    Windows), so the share directory is found from the package's own location, with
    no environment variable; the ament index (``AMENT_PREFIX_PATH``) is the last resort.
    """
    here = Path(__file__).resolve()             # <site>/floating_bridge_twin/core/config.py
    src = here.parents[2] / 'msg_config'
    if src.is_dir():
        return src
    for prefix in here.parents[3:6]:            # <site>/.. up to <site>/../../..
        share = prefix / 'share' / 'floating_bridge_twin' / 'msg_config'
        if share.is_dir():
            return share
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('floating_bridge_twin')) / 'msg_config'
    except Exception as err:  # noqa: BLE001 - any failure means "not installed"
        raise ConfigError(f'cannot find the msg_config directory: not in the source tree '
                          f'({src}), not in share/floating_bridge_twin of the install '
                          f'prefix of {here.parents[2]}, not in the ament index') from err


def load_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file that must hold a mapping; errors name the file and the problem."""
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError as err:
        raise ConfigError(f'{p}: cannot read configuration file ({err.strerror})') from err
    if size > MAX_CONFIG_BYTES:
        raise ConfigError(f'{p}: configuration file is {size} bytes, larger than the '
                          f'{MAX_CONFIG_BYTES}-byte limit')
    try:
        text = p.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f'{p}: cannot read configuration file as UTF-8 text ({err})') from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise ConfigError(f'{p}: malformed YAML{where}: {getattr(err, "problem", err)}') from err
    except RecursionError as err:
        raise ConfigError(f'{p}: YAML nesting too deep') from err
    if data is None:
        raise ConfigError(f'{p}: configuration file is empty')
    if not isinstance(data, dict):
        raise ConfigError(f'{p}: top level must be a mapping, got {type(data).__name__}')
    return data
