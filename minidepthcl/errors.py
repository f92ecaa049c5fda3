"""Errors that the CLI reports as one clean line (no traceback) with a non-zero exit code."""


class MiniDepthCLError(Exception):
    """Base class: a problem with the user's input, configuration, data or files."""


class ConfigError(MiniDepthCLError, ValueError):
    """An unknown config key, a bad value, an unknown preset / method / domain."""


class DataError(MiniDepthCLError, ValueError):
    """A missing, corrupt or malformed data file or directory."""


class CheckpointError(MiniDepthCLError, ValueError):
    """A missing, corrupt or incompatible checkpoint."""
