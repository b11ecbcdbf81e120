# The condensation filter (docs/filters.md). Budgets are likelihood evaluations per frame.
name: condensation
resampler: multinomial      # multinomial (the paper's), systematic, stratified, residual
limit_mode: clamp           # joint limits after every move: clamp or reflect
dynamics:                   # Gaussian random walk, std per frame; tuned (docs/study.md): 2x the first guess
  translation_m: 0.05       # root position
  root_rotation_deg: 8.0    # torso heading and lean
  rotation_deg: 16.0        # head and limbs
