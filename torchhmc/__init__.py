"""torchhmc: markerless multi-camera human motion capture by batched particle filtering.

Floors, bottom up: ``body`` (model, kinematics, cone geometry) and ``camera``
(rig, projection, calibration files); ``viz`` draws them; ``apps`` holds the
thin Hydra entry points.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("torchhmc")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"
