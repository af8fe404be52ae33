"""twin's version: one, pyproject.toml's, read from the installed metadata; imported on first
use of ``twin.__version__`` (importlib.metadata costs ~35 ms, which ``twin --help`` need not
pay)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("twin")
except PackageNotFoundError:  # pragma: no cover - a source tree that was never installed
    __version__ = "0+unknown"
