# expect: 4:15 localisation: `emulated` needs the simulator's ground truth
name: lab
backend: external
localisation: emulated
pool_cameras:
  - {name: pool_left, source: "0", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: pool_right, source: "1", calibration: ../../rigs/calib/pool_right.yaml}
