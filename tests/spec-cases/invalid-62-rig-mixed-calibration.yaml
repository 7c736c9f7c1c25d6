# expect: 6:3 pool_cameras: give every camera a calibration file or none
name: sim_rig
backend: sim
localisation: cameras
pool_cameras:
  - {name: pool_left, source: sim, calibration: ../../rigs/calib/pool_left.yaml}
  - {name: pool_right, source: sim}
