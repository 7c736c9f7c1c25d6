# expect: 7:50 pool_cameras[1].calibration: calibration file
name: lab
backend: external
localisation: cameras
pool_cameras:
  - {name: pool_left, source: "0", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: pool_right, source: "1", calibration: calib/nowhere.yaml}
