"""pepper_task: the application (CLI, configuration, mission runner, reports, benchmarks)."""

from pepper_task.errors import PepperTaskError

__all__ = ["PepperTaskError"]
__version__ = "0.1.0"
