# expect: 6:31 pool_cameras[0].source: `sim` is the simulator's camera
name: lab
backend: external
localisation: cameras
pool_cameras:
  - {name: pool_left, source: sim, calibration: ../../rigs/calib/pool_left.yaml}
  - {name: pool_right, source: "1", calibration: ../../rigs/calib/pool_right.yaml}
