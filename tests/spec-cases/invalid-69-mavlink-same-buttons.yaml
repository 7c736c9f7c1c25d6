# expect: 7:43 mavlink.gripper.close_button: opening and closing need two different buttons
name: same_buttons
description: The gripper opened and closed by one button.
backend: mavlink
localisation: cameras
mavlink:
  gripper: {open_button: 9, close_button: 9, servo_channel: 9}
pool_cameras:
  - {name: north, source: "rtsp://192.168.2.10/stream1", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: east, source: "rtsp://192.168.2.11/stream1", calibration: ../../rigs/calib/pool_right.yaml}
