# PARTITIONED ANNEALED, torchhmc's own filter (docs/filters.md): partitioned sampling
# along the body's `limbs` partition set (torso and head, legs, left arm, right arm)
# with `layers` annealing layers inside each partition, then a refine stage over the whole
# body. N = budget / (partitions x layers + 1).
name: partitioned_annealed
partition_set: limbs        # a partition set of the body YAML (conf/body/cones22.yaml)
layers: 1                   # annealing layers per partition (tuned, docs/benchmarks.md; 2+ anneal)
survival: 0.5               # survival rate of the tempered layers (with layers >= 2)
noise_decay: 0.7071         # random-walk std factor per layer (sqrt(0.5), with layers >= 2)
scales: [0.7, 2.0]          # children's std factors, in turn: search near and far at once (tuned)
exponent: 2.5               # the stage weights' tempering: likelihood factor ^ 2.5 (tuned)
reseed: 0.02                # share redrawn per frame, a jump proposal that brings back a lost limb (tuned; 0: off) ...
reseed_from: standard_poses # ... of each limb stage's children, the whole limb set to its part of one of init=auto's standard poses; limits: of each limb DOF, uniformly within its limits (docs/filters.md)
refine_stage:               # a last stage scored on the whole body, moving these DOFs (in the
  root_rz: 48.0             # dynamics' units, deg or m per sqrt(s)): the heading, which the
                            # torso stage cannot see (tuned); `~filter.refine_stage` leaves it out
resampler: systematic       # multinomial, systematic, stratified, residual
limit_mode: clamp           # joint limits after every move: clamp or reflect
dynamics:                   # Gaussian random walk as a diffusion: std per frame = rate x sqrt(dt),
                            # dt = 1 / fps seconds (tuned on 15 and 25 fps; at 25 fps these are
                            # 0.75 m/s, 15 deg/s, 240 deg/s per frame-interval: x 0.2)
  translation_m_per_sqrt_s: 0.15       # root position
  root_rotation_deg_per_sqrt_s: 3.0    # torso heading and lean (tuned; the torso stage cannot see heading)
  rotation_deg_per_sqrt_s: 48.0        # head and limbs
