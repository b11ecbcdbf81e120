# The apf filter in PARSEC bodytrack's form (docs/filters.md): the random walk's std
# shrinks by a fixed sqrt(0.5) per layer, no crossover. `filter=apf` is [4]'s full form.
name: apf
resampler: multinomial      # multinomial (the paper's), systematic, stratified, residual
limit_mode: clamp           # joint limits after every move: clamp or reflect
dynamics:                   # Gaussian random walk, std per second (per frame: divided by the fps)
  translation_m_per_s: 0.75       # root position (tuned at 15 fps, docs/study.md: 0.05 m per frame)
  root_rotation_deg_per_s: 120.0  # torso heading and lean (8 degrees per frame at 15 fps)
  rotation_deg_per_s: 240.0       # head and limbs (16 degrees per frame at 15 fps)
layers: 3                   # annealing layers; each frame has budget / layers particles
survival: 0.5               # each layer's exponent makes this share of particles survive
diffusion: fixed            # the walk's std times noise_decay ^ layer
noise_decay: 0.7071067811865476  # sqrt(0.5)
crossover: 0.0              # no crossover
