# expect: 6:3 pool_cameras: needs exactly 2 cameras
name: one_camera
backend: sim
localisation: cameras
pool_cameras:
  - {name: pool_left, source: sim}
