"""The version of the distribution cosim ships in; pyproject.toml is its one home."""
from importlib.metadata import PackageNotFoundError, version

try:
    VERSION = version("esoservo")
except PackageNotFoundError:   # run from a source tree that was never installed
    VERSION = "unknown"
