# torchhmc-track: track a sequence with a particle filter (torchhmc's own by default).
#   torchhmc-track data=outputs/seq/walking filter=partitioned_qrs budget=1000 out=outputs/runs/walk
defaults:
  - body: cones22             # the tracker's model (sized to the subject's truth with init=ground_truth, to the silhouettes with init=auto)
  - filter: partitioned_annealed  # conf/filter/NAME.yaml: partitioned_annealed (torchhmc's own), or the paper's condensation, qrs, partitioned, partitioned_qrs, apf
  - cues: all_edges           # conf/cues/NAME.yaml: all_edges (the paper's three and the edge cue), all (the paper's), silhouette, dual, skin
  - observe: default          # conf/observe/default.yaml
  - override hydra/job_logging: stdout
  - _self_

data: default                 # a sequence folder, a bodytrack folder, or a built-in name (default, walking, ...)
out: outputs/track            # the run folder (written whole, or not at all: docs/tracking.md)
overwrite: false              # replace a run folder torchhmc made before (never a mix of runs)
budget: 1000                  # likelihood evaluations per frame and run
runs: 1                       # independent runs, one tensor
seed: 0
device: cpu                   # cpu or cuda
threads: null                 # threads of every pool (torch, numba, OpenCV); null: OMP_NUM_THREADS if set, else the cores this process may use
init: null                    # null: ground_truth where the sequence has truth, else auto; ground_truth (fit to the truth's first frames), file, or auto (found in the images: docs/tracking.md)
init_file: null               # with init=file: a YAML of DOF values (degrees, metres) or an .npz with `pose`
init_noise: 1.0               # the initial particles' spread, in units of the dynamics' std
dynamics_scale: 1.0           # multiplies the filter's dynamics std (and its refine stage's)
auto_init:                    # init=auto's search for the first pose (docs/tracking.md); the defaults are SearchKnobs' (torchhmc/initial_pose/auto_search.py)
  particles: 3000             # particles of the search on the first frame (an integer >= 1)
  layers: 12                  # its annealing layers (an integer >= 1)
  twin_particles: 2000        # particles of the second search, from the best pose turned by 180 degrees
  twin_layers: 8              # its layers
  follow_particles: 600       # particles of each short search that follows a heading over the first second
  follow_layers: 5            # their layers
  position_m: 0.05            # the first layer's spread of the root's position, metres (> 0)
  tilt_deg: 5.0               # of the root's tilt (lean), degrees (> 0)
  heading_deg: 20.0           # of the heading, degrees (> 0)
  limbs_deg: 15.0             # of every other rotation (limbs, neck, head), degrees (> 0)
  shrink: 0.8                 # the spread's factor per layer (> 0 and < 1)
  face_frames: 5              # of the first second's 5 observations, how many the face's skin blobs vote on the heading in (an integer >= 1)
start: 0                      # first frame
frames: null                  # how many frames (null: to the end)
smooth: none                  # offline smoothing: none, ffbs (every frame given all of them), lag:N (given N frames more), passes:K (K tracking passes, backwards and forwards in turn, smoothed over all their clouds) or fit[:S[:W]] (the estimate fitted to the silhouettes by S gradient steps, temporal weight W); reported beside the filtered estimate (docs/tracking.md)
fit_move: 0                   # after every frame's filter step, the estimate takes this many gradient steps down the frame's silhouette cost and its cloud follows where the cues agree (0: off; 10 measured: docs/tracking.md, "The fit move"); about 1.4x the loop's time, for offline runs
fit_move_every: 1             # the fit move on every this-many-th frame only (1: every frame; the move's cost divided by it)
search_diagnostic: true       # with ground truth: score the truth's pose against the estimate (docs/tracking.md)
fit_check: true               # measure the estimate against the silhouettes; a poor fit exits 2, the run kept (docs/tracking.md, "Fit check"); false: not measured
overlay: true                 # overlay videos of the estimate (H.264, one per camera and a mosaic)
plot: true                    # errors.png: joint error per frame and per joint (with ground truth)
tensorboard: true             # a TensorBoard log
compile: false                # the likelihood's kernel through torch.compile (cues backend torch-compile)
progress: true

# Hydra writes nothing itself: the run folder is staged and renamed into place
# whole, with the composed config in its .hydra/ (torchhmc.apps.common.save_config).
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
