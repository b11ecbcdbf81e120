# A rig read from a calibration file or folder in any supported format:
#   torchhmc-draw rig=calibration rig.calibration=/path/to/calib.toml
# format: easymocap | toml | bouguet | rig, or null to guess from the path.
# translation_unit: the unit of a TOML file's translations (m, cm, mm).
calibration: ???
format: null
translation_unit: m
