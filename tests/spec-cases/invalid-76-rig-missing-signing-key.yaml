# expect: 9:21 mavlink.signing_key_file: signing key file
name: lab_bluerov_signed
description: ArduSub over TCP with message signing, its key file not where the rig says.
backend: mavlink
localisation: cameras
mavlink:
  url: "tcpout:192.168.2.2:5777"
  gripper: {open_button: 9, close_button: 10, servo_channel: 9}
  signing_key_file: keys/missing.key
pool_cameras:
  - {name: north, source: "rtsp://192.168.2.10/stream1", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: east, source: "rtsp://192.168.2.11/stream1", calibration: ../../rigs/calib/pool_right.yaml}
