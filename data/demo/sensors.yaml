# Rig on the chaser: I is the IMU body frame, C0 the visible and C1 the thermal camera.
# T_I_C1 = T_I_C0 * inverse(T_C1_C0 of camchain.yaml).
# The cameras look along +x of the IMU (camera z = IMU x, camera x = -IMU y, camera y = -IMU z).
imu0:
  update_rate: 200.0
  gyroscope_noise_density: 1.7e-4       # rad/s/sqrt(Hz)
  gyroscope_random_walk: 2.0e-5         # rad/s^2/sqrt(Hz)
  accelerometer_noise_density: 2.0e-3   # m/s^2/sqrt(Hz)
  accelerometer_random_walk: 3.0e-4     # m/s^3/sqrt(Hz)
cam0:
  name: visible
  T_imu_cam:
  - [0.0, 0.0, 1.0, 0.05]
  - [-1.0, 0.0, 0.0, 0.03]
  - [0.0, -1.0, 0.0, 0.00]
  - [0.0, 0.0, 0.0, 1.0]
  vo_sigma_position: [0.005, 0.01]
  vo_sigma_rotation: 0.004
cam1:
  name: thermal
  T_imu_cam:
  - [0.0174524, 0.0, 0.9998477, 0.0500473]
  - [-0.9998477, 0.0, 0.0174524, -0.0300085]
  - [0.0, -1.0, 0.0, 0.002]
  - [0.0, 0.0, 0.0, 1.0]
  vo_sigma_position: [0.008, 0.015]
  vo_sigma_rotation: 0.006
gravity_T: [0.0, 0.0, -9.81]
