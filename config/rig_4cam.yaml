# Default synthetic rig: 4 cameras at the corners of a 7 m x 7 m square around a capture
# area of about 4 m x 4 m centred on the world origin, 2.1-2.4 m high, looking at (0, 0, 0.9) m.
# 640x480 at 60 fps, mild barrel distortion (plumb_bob). Keys: hmmapf_ros/render/rig.py.
format: hmmapf_ros/camera_rig
version: 1
fps: 60.0
defaults:
  size: [640, 480]
  fx: 500.0
  fy: 500.0
  cx: 319.5
  cy: 239.5
  D: [-0.08, 0.02, 0.0, 0.0, 0.0]
cameras:
  - name: cam0
    position: [3.5, -3.5, 2.3]
    look_at: [0.0, 0.0, 0.9]
  - name: cam1
    position: [3.5, 3.5, 2.2]
    look_at: [0.0, 0.0, 0.9]
  - name: cam2
    position: [-3.5, 3.5, 2.4]
    look_at: [0.0, 0.0, 0.9]
  - name: cam3
    position: [-3.5, -3.5, 2.1]
    look_at: [0.0, 0.0, 0.9]
