cam0:
  camera_model: pinhole
  intrinsics: [520.0, 518.5, 319.6, 241.3]
  distortion_model: radtan
  distortion_coeffs: [-0.28, 0.09, 0.0004, -0.0006, -0.012]
  resolution: [640, 480]
  rostopic: /visible/image_raw
cam1:
  T_cn_cnm1:
  - [0.9998477, 0.0000000, 0.0174524, -0.0600000]
  - [0.0000000, 1.0000000, 0.0000000, 0.0020000]
  - [-0.0174524, 0.0000000, 0.9998477, 0.0010000]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  intrinsics: [180.2, 180.9, 79.4, 60.6]
  distortion_model: radtan
  distortion_coeffs: [-0.21, 0.05, 0.0008, 0.0003]
  resolution: [160, 120]
  rostopic: /thermal/image_raw
