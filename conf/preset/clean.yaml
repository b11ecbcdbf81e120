# Render preset "clean": an easy synthetic sequence. Every knob is here; a
# user's preset may instead say `base: clean` and override a few keys.
# Units: metres (_m), seconds (_s), grey levels (0..255), else plain factors.
# docs/render.md explains each knob.
name: clean
description: little noise, steady light, one distractor, a faint shadow, close-fitting clothes

# --- person (drawn once per subject seed) ---
radii_variation: 0.06            # relative std of body girths across subjects
cross_section_aspect: [0.80, 0.95]  # ratio of a limb's two cross-section radii
shirt_widening: [1.00, 1.08]     # clothes over the torso and arms, factor on the radii
trousers_widening: [1.00, 1.08]  # clothes over the pelvis and legs
hair: true                       # a dark hair cap on the back and top of the head
hair_volume: [1.03, 1.08]        # hair cap size relative to the head
skin_luma: [110, 190]            # luma Y of the skin tone (YCrCb), 0..255
ambient: 0.55                    # light share that ignores the surface normal

# --- scene (drawn once per scene seed) ---
room_margin_m: 2.0               # walls this far beyond the outermost camera
wall_height_m: 3.0
texture_contrast: 0.08           # relative amplitude of floor and wall textures
texture_scale_m: 0.6             # coarsest texture blobs
floor_tile_m: 0.5                # floor tiles (0: none)
distractors: 1                   # static skin-coloured posters and boxes
distractor_size_m: [0.35, 0.55]  # their edge lengths
shadow_strength: 0.12            # darkening at the shadow's centre, 0..1
shadow_softness: 0.6             # fraction of the shadow radius over which it fades
shadow_scale: 1.0                # shadow size relative to the person's footprint

# --- sensor (per frame) ---
noise_sigma: 1.0                 # Gaussian pixel noise, grey levels
drift_amplitude: 0.0             # largest relative change of a camera's gain
drift_period_s: 12.0             # period of the slow gain drift
fps: 25.0                        # frame rate: frame index -> seconds
