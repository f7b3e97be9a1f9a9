"""The project's error hierarchy: one base, a few subclasses.

Messages are built first and name the offending argument, its value and unit;
wrapped errors are chained with ``raise ... from err``.
"""


class BridgeTwinError(Exception):
    """Base of every error raised on purpose by floating_bridge_twin."""


class ConfigError(BridgeTwinError, ValueError):
    """A configuration value or file is invalid (names the key)."""


class InputError(BridgeTwinError, ValueError):
    """A run-time input (vehicle speed, position, mass, state array) is invalid."""


class NumericalError(BridgeTwinError, ArithmeticError):
    """The simulation diverged or produced a non-finite state."""


class RecordingError(BridgeTwinError, OSError):
    """An MCAP recording could not be written (exists, unwritable, disk full)."""


class BagError(BridgeTwinError, ValueError):
    """A bag or recording could not be read (missing, truncated, corrupt, wrong schema)."""


class BackendError(BridgeTwinError, RuntimeError):
    """A compute back-end could not start, be reached or run the same code (names the
    back-end, its address or the worker)."""
