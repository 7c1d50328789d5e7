"""Errors that reach the user as one line and exit code 2."""

__all__ = ["QbotLabError", "ConfigError", "AssetError", "RunFileError", "SimulationError", "UnstableFitError"]


class QbotLabError(Exception):
    """A problem the user can fix: the CLI prints its message and exits with code 2."""


class ConfigError(QbotLabError, ValueError):
    """An invalid configuration value or key."""


class AssetError(QbotLabError, FileNotFoundError):
    """A model asset (MJCF file) is missing or does not compile."""


class RunFileError(QbotLabError):
    """A run file is missing, truncated, corrupt or of an incompatible schema."""


class SimulationError(QbotLabError, RuntimeError):
    """MuJoCo warned, or the state became non-finite: the run is not trustworthy."""


class UnstableFitError(QbotLabError):
    """An identified operator came out unstable on its training runs: a lower order may fit where this one cannot."""
