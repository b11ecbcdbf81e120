# The default trinocular rig: three 640x480 cameras, 2.5 m high, outside a
# 4 x 3 m floor area (x in [-2, 2], y in [-1.5, 1.5], metres, z up), each
# looking at a point 1 m above the area's centre. All three see a standing
# person whole anywhere in the central 2 x 1.5 m, and most of the 4 x 3 m
# area (tests/camera/test_calibration.py checks the centre region). Mild barrel
# distortion as on real lenses, OpenCV order (k1, k2, p1, p2, k3).
name: trinocular
image_size: [640, 480]
cameras:
  - name: cam0
    position: [-3.5, -3.0, 2.5]
    look_at: [0.0, 0.0, 1.0]
    focal_px: 500.0
    distortion: [-0.08, 0.02, 0.0005, -0.0003, 0.0]
  - name: cam1
    position: [3.5, -3.0, 2.5]
    look_at: [0.0, 0.0, 1.0]
    focal_px: 500.0
    distortion: [-0.07, 0.015, -0.0004, 0.0002, 0.0]
  - name: cam2
    position: [0.0, 3.8, 2.5]
    look_at: [0.0, 0.0, 1.0]
    focal_px: 500.0
    distortion: [-0.075, 0.018, 0.0003, 0.0004, 0.0]
