# Per-frame observations: silhouettes, foreground samples, skin blobs
# (torchhmc/observe, docs/observe.md). Read by
# torchhmc.observe.observation.observer_from_config; a key left out takes
# the value given here, an unknown key is an error.

# Where silhouettes come from: "background" (a background model learned
# from the sequence's background plates, or from its first frames when it
# has none), "given" (the sequence's own foreground masks, e.g. bodytrack's FG*),
# "person" (no background: the person segmenter's mask of every frame and camera,
# for a recording without plates whose person never leaves their spot or shares
# the scene with others; the segment extra, 60-300 ms per image: docs/observe.md),
# or "auto": "given" for a sequence that has its own masks (bodytrack's FG*,
# with one logged line), else "background" (a rendered sequence's masks are
# ground truth, never observed).
segmentation: auto
# Frames the background model learns from when the sequence has no plates
# (each pixel takes their median, so the person must uncover it in most of them).
learn_frames: 25
# Which: "clip" (spread evenly over the whole clip: a walker who barely moves
# in the first second is still left out of the median) or "start" (the first
# learn_frames). A person who stands still through the whole clip needs plates.
learn_from: clip
# Learn it again with the person masked out: per frame and camera, where the
# other cameras' visual hull puts them (docs/observe.md). Helps where the person
# covers a pixel in most frames (walking along a camera's line of sight).
learn_refine: true
# A person who never leaves their spot stays in a background learned from the
# clip. "pose": learn it outside the person instead, where a pretrained person
# segmenter (MediaPipe's BlazePose, the segment extra: pip install
# 'torchhmc[segment]' && pip install --no-deps mediapipe==0.10.14) puts them in
# each learning frame, and fill what they cover in every frame from around it
# (docs/observe.md). Replaces learn_refine; unused with plates; statistical model
# only. "none": no segmenter.
person_segmenter: none
# The segmenter's masks are widened by this many pixels before learning.
person_widen_px: 9

# Background model: "statistical" (per-pixel mean and sigma, shadow test
# on brightness ratio and chroma; the default, see docs/observe.md for the
# comparison) or "mog2" (OpenCV's BackgroundSubtractorMOG2 with shadows).
model: statistical
# statistical: a pixel changed when the sum of its 3 absolute channel
# differences to the background exceeds threshold * sigma.
threshold: 6.0
# Per-channel noise standard deviation, grey levels: the sigma of a model
# learned from one plate, and the floor of a sigma estimated from frames
# (MOG2: its variance floor, noise_sigma^2).
noise_sigma: 4.0
# statistical: the largest chromatic distortion |I - alpha B| of a shadow, in sigmas.
chroma_threshold: 2.0
# Both models: a shadow is at least this fraction of the background's
# brightness (darker is foreground). 1 turns shadow suppression off.
shadow_min_ratio: 0.4
# statistical: divide out a global brightness change per camera (auto exposure, flicker).
gain_compensation: true
# mog2: squared Mahalanobis distance threshold (OpenCV's varThreshold).
mog2_var_threshold: 16.0
# mog2: model update rate per segmented frame (0 keeps the learned model).
mog2_learning_rate: 0.0

# Clean-up of the background model's masks (not of given masks).
# Diameters of the elliptic opening and closing, pixels (0 or 1: none).
open_px: 3
close_px: 5
# Holes smaller than this are filled, pixels.
hole_area: 200
# Components smaller than this are dropped, pixels.
min_area: 300

# Skin blobs (switched off by itself, with one logged note, on grey images).
skin: true
# Inclusive ranges of OpenCV's 8-bit Y, Cr, Cb.
skin_y: [40, 255]
skin_cr: [133, 173]
skin_cb: [77, 127]
# Only skin pixels inside the silhouette count.
skin_in_foreground: true
# Diameter of the opening that drops skin specks, pixels (0 or 1: none).
skin_open_px: 3
# Blobs smaller than this are dropped, pixels.
min_blob_area: 30
# Blobs kept per camera, largest first.
max_blobs: 4

# Edge maps for the edge cue (torchhmc/observe/edges.py, docs/observe.md): the grey
# image's gradient magnitude within edge_dilate_px of the silhouette, scaled so that
# its edge_percentile within that region is full strength, blurred by edge_blur_px.
edges: true
edge_dilate_px: 9
edge_blur_px: 2.0
edge_percentile: 90.0

# Foreground pixels sampled per camera and frame (stratified, no repeats).
num_samples: 500
# Seed of the samples; a frame's samples depend on (seed, frame index) only.
seed: 0

# Observe large images at a reduced resolution: when the largest camera has more
# pixels than this, every image is shrunk by the smallest integer k that brings it
# to at most this many (k x k area averages, cv2.INTER_AREA) before background
# subtraction, and the cameras' intrinsics are scaled to match (Rig.scaled).
# 307200 = 640 x 480: a 1080 x 1920 camera is observed at 360 x 640 (k 3), a
# 640 x 480 rig as it is. 0: full resolution.
max_pixels: 307200
