"""harness: a plugin-based benchmark for learning-based controllers of multi-agent systems."""

__version__ = "0.1.0"

from harness.hookspecs import hookimpl  # noqa: E402  (re-exported for plugins)

__all__ = ["hookimpl", "__version__"]
