# yaml-language-server: $schema=../schema/rig.schema.json
# The simulator localised by the real pipeline: the pool cameras are rendered at 10 Hz, the
# hull's marker is found with OpenCV's aruco, triangulated, and fused with the IMU and compass,
# using the simulator's exact camera calibration.
name: sim_cameras
description: Simulated pool cameras, camera localisation with the exact calibration.
backend: sim
localisation: cameras
pool_cameras:
  - {name: pool_left, source: sim}
  - {name: pool_right, source: sim}
