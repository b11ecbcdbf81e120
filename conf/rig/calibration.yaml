# A rig read from a calibration file or folder in any supported format:
#   torchhmc-draw rig=calibration rig.calibration=/path/to/calib.toml
# format: easymocap | toml | bouguet | qualisys | rig, or null to guess from the path.
# translation_unit: the unit of a TOML file's translations (m, cm, mm), or auto:
# the file's [metadata] translation_unit, else mm when its cameras stand 50 units
# apart or more (anipose, FreeMoCap), else m (Pose2Sim); the choice is logged.
calibration: ???
format: null
translation_unit: auto
