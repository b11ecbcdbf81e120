# Render preset "hard": real sensor noise, drifting light, several skin-like
# distractors, a stronger shadow, baggy clothes, more varied bodies. Every
# knob is here. Units: metres (_m), seconds (_s), grey levels, else factors.
# docs/render.md explains each knob.
name: hard
description: sensor noise, illumination drift, skin-like distractors, strong shadow, baggy clothes

# --- person (drawn once per subject seed) ---
radii_variation: 0.14
cross_section_aspect: [0.65, 0.90]
shirt_widening: [1.12, 1.40]
trousers_widening: [1.15, 1.50]
hair: true
hair_volume: [1.05, 1.20]
skin_luma: [80, 200]
ambient: 0.45

# --- scene (drawn once per scene seed) ---
room_margin_m: 1.5
wall_height_m: 3.0
texture_contrast: 0.30
texture_scale_m: 0.35
floor_tile_m: 0.4
distractors: 6
distractor_size_m: [0.30, 0.90]
shadow_strength: 0.45
shadow_softness: 0.5
shadow_scale: 1.3

# --- sensor (per frame) ---
noise_sigma: 4.0
drift_amplitude: 0.12
drift_period_s: 7.0
fps: 25.0
