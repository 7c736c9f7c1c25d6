# expect: 5:14 marker.id: DICT_4X4_50 has ids 0..49, got 50
name: lab
backend: external
localisation: cameras
marker: {id: 50, side_m: 0.2}
pool_cameras:
  - {name: pool_left, source: "0", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: pool_right, source: "1", calibration: ../../rigs/calib/pool_right.yaml}
