# The partitioned_qrs filter (docs/filters.md). Budgets are likelihood evaluations per frame.
name: partitioned_qrs
resampler: multinomial      # multinomial (the paper's), systematic, stratified, residual
limit_mode: clamp           # joint limits after every move: clamp or reflect
weighting: incremental      # stage m by l_m / l_(m-1) (MacCormick & Isard); cumulative: by l_m,
                            # Table 1 line 9 read literally (docs/filters.md)
sobol_seed: 0               # salt of every run's Sobol scramble (an integer >= 0; the runs' own
                            # scrambles come from their generators: docs/filters.md)
dynamics:                   # Gaussian random walk, std per second (per frame: divided by the fps)
  translation_m_per_s: 0.75       # root position (tuned at 15 fps, docs/study.md: 0.05 m per frame)
  root_rotation_deg_per_s: 120.0  # torso heading and lean (8 degrees per frame at 15 fps)
  rotation_deg_per_s: 240.0       # head and limbs (16 degrees per frame at 15 fps)
