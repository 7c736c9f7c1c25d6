# expect: ok
# A BlueROV2-class vehicle on the topside's usual port, with the lab's two pool cameras.
name: lab_bluerov
description: ArduSub over MAVLink; the gripper on buttons 9 and 10, its servo on channel 9.
backend: mavlink
localisation: cameras
mavlink:
  url: "udpin:0.0.0.0:14550"
  mode: manual
  gripper: {open_button: 9, close_button: 10, servo_channel: 9}
  depth: scaled_pressure2
pool_cameras:
  - {name: north, source: "rtsp://192.168.2.10/stream1", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: east, source: "rtsp://192.168.2.11/stream1", calibration: ../../rigs/calib/pool_right.yaml}
