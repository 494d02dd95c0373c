"""pepper_task: the application (CLI, configuration, mission runner, reports, benchmarks)."""

from core.errors import PepperTaskError

__all__ = ["PepperTaskError"]
__version__ = "0.1.0"
