"""torchhmc: markerless multi-camera human motion capture by batched particle filtering.

The packages stand in layers, each importing only from those below it: the table in
docs/architecture.md ("Rules the code keeps"), checked by tests/test_layers.py.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("torchhmc")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"
