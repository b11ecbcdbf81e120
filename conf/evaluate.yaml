# torchhmc-evaluate: the paper's filter comparison (docs/study.md). Every job of
# the grid (sequence x filter x budget, set by the study preset) runs its R runs
# as one tensor and writes one record into `out`; a study started again skips
# the jobs already done.
#   torchhmc-evaluate study=quick out=outputs/study/quick
#   torchhmc-evaluate study=paper out=outputs/study/paper hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1
#   torchhmc-evaluate study=quick out=DIR data=/my/seq1,/my/seq2     # a user's own sequence folders
#   torchhmc-evaluate study=paper out=DIR mocap=/data/mocap           # the recordings elsewhere
defaults:
  - body: cones22
  - filter: partitioned_qrs   # swept by the study preset
  - cues: all
  - observe: default
  - _self_
  - study: quick              # conf/study/NAME.yaml: quick, paper, tune
  - override hydra/job_logging: stdout

out: ???                      # the results folder
data: null                    # a clip named in `sequences` or a sequence folder (swept by the study)
budget: 1000                  # likelihood evaluations per frame and run (swept by the study)
runs: 30                      # independent runs per job, one tensor
renderings: 1                 # the runs split into this many blocks, each on its own rendering of the clip (docs/study.md)
seed: 0                       # the runs' random streams (the same for every job)
start: 0                      # first frame
frames: null                  # how many frames (null: to the end)
init: ground_truth            # the first pose: fitted to the first frames of the truth (auto: found in the images, searched as auto_init says)
init_file: null
auto_init:                    # with init=auto: the search for the first pose (docs/tracking.md); the defaults are SearchKnobs' (torchhmc/initial_pose/auto_search.py)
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
init_noise: 1.0               # the initial particles' spread, in units of the dynamics' std
dynamics_scale: 1.0           # multiplies the filter's dynamics std (the tuning sweep's knob)
label: null                   # a suffix of the job's name, for sweeps over other settings
sequences_dir: ${out}/sequences   # where the study's clips are rendered, once
mocap: null                   # the recordings' folder; a clip's relative motion/skeleton paths are in it
                              # (null: ../shared/data/mocap beside the repository, from any working folder)
sequences: {}                 # the study's clips by name (see conf/study/paper.yaml)
metrics:
  failure_mm: 100.0           # a joint fails when its error exceeds this
  pck_mm: 150.0               # PCK: share of joints within this
  lost_mm: 250.0              # a run is lost when its mean joint error stays above this ...
  lost_min_frames: 25         # ... from some frame to the end, for at least this many frames
  bootstrap: 1000             # draws for the 95 % intervals over runs
  confidence: 0.95
device: cpu                   # cpu or cuda
threads: null                 # threads of every pool per job (torch, numba, OpenCV); null: OMP_NUM_THREADS if set, else the cores this process may use; 1 with joblib n_jobs=cores
compile: false
search_diagnostic: true       # score the truth's pose against the estimates (cue_fault_share, search_gap_nats)
tensorboard: true             # per-frame error, dispersion, ESS and the final metrics as hparams
progress: true

hydra:
  mode: MULTIRUN
  sweep:
    dir: ${out}/hydra/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
