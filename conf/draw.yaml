# torchhmc-draw: the body model in a pose, projected into every camera of a
# rig, as one PNG with a panel per camera. Until the tracker lands this is
# the demo's main job.
defaults:
  - body: cones22        # conf/body/NAME.yaml
  - rig: trinocular      # conf/rig/NAME.yaml; rig=calibration rig.calibration=PATH for a file
  - override hydra/job_logging: stdout
  - _self_

out: outputs/draw        # folder for model.png and the config record .hydra/ (written whole)
overwrite: false         # replace a folder torchhmc-draw made before
threads: null            # threads of every pool (torch, numba, OpenCV); null: OMP_NUM_THREADS if set, else the cores this process may use
show_samples: false      # overlay the cone sample points (white visible, red hidden)
pattern:                 # sample points per segment: along × across the cone
  along: 5
  across: 4
# The pose: rotations in degrees, translations in metres; DOFs not named keep
# the body's neutral pose. A walking stride with a wave, turned 30 degrees.
pose:
  root_tx: 0.2
  root_ty: -0.1
  root_tz: 0.93
  root_rz: 30
  root_rx: 5
  neck_flex: 10
  neck_yaw: -20
  l_shoulder_flex: 40
  l_shoulder_abd: 15
  l_elbow_flex: 60
  r_shoulder_flex: -20
  r_shoulder_abd: 100
  r_elbow_flex: 70
  l_hip_flex: -20
  l_knee_flex: 15
  r_hip_flex: 30
  r_knee_flex: 40

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
