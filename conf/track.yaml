# torchhmc-track: track a sequence with a particle filter (torchhmc's own by default).
#   torchhmc-track data=outputs/seq/walking filter=partitioned_qrs budget=1000 out=outputs/runs/walk
defaults:
  - body: cones22             # the tracker's model (sized to the subject with init=ground_truth)
  - filter: partitioned_annealed  # conf/filter/NAME.yaml: partitioned_annealed (torchhmc's own), or the paper's condensation, qrs, partitioned, partitioned_qrs, apf
  - cues: all                 # conf/cues/NAME.yaml: all, silhouette, dual, skin
  - observe: default          # conf/observe/default.yaml
  - override hydra/job_logging: stdout
  - _self_

data: default                 # a sequence folder, a bodytrack folder, or a built-in name (default, walking, ...)
out: outputs/track            # the run folder
budget: 1000                  # likelihood evaluations per frame and run
runs: 1                       # independent runs, one tensor
seed: 0
device: cpu                   # cpu or cuda
init: ground_truth            # ground_truth (fit to the first frame of the truth) or file
init_file: null               # with init=file: a YAML of DOF values (degrees, metres) or an .npz with `pose`
init_noise: 1.0               # the initial particles' spread, in units of the dynamics' std
start: 0                      # first frame
frames: null                  # how many frames (null: to the end)
search_diagnostic: true       # with ground truth: score the truth's pose against the estimate (docs/tracking.md)
overlay: true                 # overlay videos of the estimate (H.264, one per camera and a mosaic)
plot: true                    # errors.png: joint error per frame and per joint (with ground truth)
tensorboard: true             # a TensorBoard log
compile: false                # torch.compile the likelihood's hot kernels
progress: true

hydra:
  run:
    dir: ${out}
  output_subdir: .hydra
  job:
    chdir: false
