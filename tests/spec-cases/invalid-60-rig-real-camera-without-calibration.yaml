# expect: 7:5 pool_cameras[1].calibration: a real camera needs a calibration file
name: lab
backend: external
localisation: cameras
pool_cameras:
  - {name: pool_left, source: "0", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: pool_right, source: "rtsp://192.168.2.11/stream1"}
