# torchhmc-synth: a synthetic multi-camera sequence from a mocap file or a
# built-in motion (walking, arm_waving, pointing, jumping_jacks, bending).
#   torchhmc-synth motion=walking out=outputs/seq/walking
#   torchhmc-synth motion=../shared/data/mocap/cmu/13_30.amc skeleton=../shared/data/mocap/cmu/01.asf \
#       out=outputs/seq/fitness preset=hard seconds=20 start=2
defaults:
  - body: cones22          # the tracker's model: fitted for the stored poses and the residual
  - rig: trinocular        # conf/rig/NAME.yaml; rig=calibration rig.calibration=PATH for a file
  - preset: clean          # conf/preset/clean.yaml or hard.yaml: every rendering knob
  - override hydra/job_logging: stdout
  - _self_

motion: walking            # a built-in motion's name, or a .bvh / .amc file
skeleton: null             # the .asf of an .amc (default: SUBJECT.asf beside it)
skeleton_map: auto         # conf/joint_map/NAME.yaml or a path; auto: the first that fits
out: ???                   # the sequence folder to write
seconds: null              # clip length (null: all of a recording, 10 s of a built-in motion)
start: 0.0                 # seconds into the recording where the clip starts
clip: null                 # seconds of the recording to use from `start` (null: what `seconds` needs)
loop: none                 # none, or pingpong: play the clip forward and backward until `seconds`
fps: 25                    # frame rate of the sequence
seed: 0                    # the person, the scene and the noise
video: mp4                 # mp4 (OpenCV mp4v) or png (lossless frames)
overwrite: false           # replace a sequence already in `out`
fit_fps: 5                 # rate of the body-model fit stored beside the ground truth (0: none)
centre: true               # move the motion's median pelvis over the floor area's centre
progress: true             # a progress bar
threads: null              # threads of every pool (torch, numba, OpenCV); null: OMP_NUM_THREADS if set, else the cores this process may use

# No Hydra run folder: the sequence folder is the output, and metadata.json
# records the settings.
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
