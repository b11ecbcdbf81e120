# The condensation filter (docs/filters.md). Budgets are likelihood evaluations per frame.
name: condensation
resampler: multinomial      # multinomial (the paper's), systematic, stratified, residual
limit_mode: clamp           # joint limits after every move: clamp or reflect
dynamics:                   # Gaussian random walk, standard deviation per frame
  translation_m: 0.025      # root position
  root_rotation_deg: 4.0    # torso heading and lean
  rotation_deg: 8.0         # head and limbs
