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
refine_stage:               # a last stage scored on the whole body, moving these DOFs (rate per
  root_rz: 240.0            # second, deg/s or m/s): the heading, which the torso stage cannot
                            # see (tuned); `~filter.refine_stage` leaves the stage out
resampler: systematic       # multinomial, systematic, stratified, residual
limit_mode: clamp           # joint limits after every move: clamp or reflect
dynamics:                   # Gaussian random walk, std per second (per frame: divided by the fps)
  translation_m_per_s: 0.75       # root position
  root_rotation_deg_per_s: 15.0   # torso heading and lean (tuned; the torso stage cannot see heading)
  rotation_deg_per_s: 240.0       # head and limbs
