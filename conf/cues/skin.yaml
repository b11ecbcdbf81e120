# One cue alone: skin. log p = -sharpness * (sum of weight * cost),
# every cost in [0, 1] (docs/cues.md).
silhouette: 0.0              # weight of the silhouette cue (model points outside the mask)
dual: 0.0                    # weight of the dual silhouette cue (silhouette not covered by the model)
skin: 0.5                    # weight of the skin blob cue (head and hands far from skin blobs)
sharpness: 30.0              # scales the summed costs into a log-likelihood
skin_max_distance_px: 40.0   # a head or hand this far from every blob costs 1 (robust to misses)
pattern_along: 5             # sample points per cone: along the axis ...
pattern_across: 4            # ... times across it
hidden_parts: true           # closed-form hidden part removal for the sample points
placement: image             # sample points placed in the image from the projected axis, or world (3D)
dual_method: area            # area (fast, from the model's points) or samples (silhouette pixels)
skin_hidden: score           # a head or hand another part hides: score (as seen) or skip (docs/cues.md)
silhouette_beyond_image: outside  # a sample point beyond the image: outside the silhouette (the paper's form) or unseen (left out; docs/cues.md)
block: 1024                  # poses per block (bounds memory; 30 000 particles stay under 1 GB)
backend: auto                # the sample-counts kernel: auto (numba on CPU, else torch), numba, torch, torch-compile
