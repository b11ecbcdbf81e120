# The apf filter (docs/filters.md): Deutscher and Reid's annealed particle filter, the
# paper's [4], in its full form. Budgets are likelihood evaluations per frame.
# `filter=apf_bodytrack` is the fixed-decay form of PARSEC bodytrack (no crossover).
name: apf
resampler: multinomial      # multinomial (the paper's), systematic, stratified, residual
limit_mode: clamp           # joint limits after every move: clamp or reflect
dynamics:                   # Gaussian random walk, std per second (per frame: divided by the fps)
  translation_m_per_s: 0.75       # root position (tuned at 15 fps, docs/study.md: 0.05 m per frame)
  root_rotation_deg_per_s: 120.0  # torso heading and lean (8 degrees per frame at 15 fps)
  rotation_deg_per_s: 240.0       # head and limbs (16 degrees per frame at 15 fps)
layers: 3                   # annealing layers; each frame has budget / layers particles
survival: 0.5               # each layer's exponent makes this share of particles survive
diffusion: adaptive         # layer 0 moves by the walk; later layers by noise whose covariance is
diffusion_scale: 0.125      # ... this times the resampled particles' covariance (soft partitioning;
                            # below ~0.33 the cloud narrows layer by layer, docs/filters.md)
noise_decay: 0.7071067811865476  # sqrt(0.5): the walk's std factor per layer (used with diffusion: fixed)
crossover: 0.1              # share of children that take one part from another particle
crossover_parts: subtrees   # the parts: a partition set of the body YAML (torso, head, legs, arms)
