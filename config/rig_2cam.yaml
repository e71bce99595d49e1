# Two cameras of the default rig (hmmapf_ros/render/rig.py documents the keys): adjacent
# corners, 90 degrees apart, as in the paper's 2-camera experiments.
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
