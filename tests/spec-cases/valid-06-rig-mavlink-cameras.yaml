# expect: ok
# A BlueROV2-class vehicle with its front camera (BlueOS sends H.264 over RTP to UDP 5600).
name: lab_bluerov_front
description: ArduSub over MAVLink with the front camera through GStreamer.
backend: mavlink
localisation: cameras
mavlink:
  url: "udpin:0.0.0.0:14550"
  gripper: {open_button: 9, close_button: 10, servo_channel: 9}
pool_cameras:
  - {name: north, source: "rtsp://192.168.2.10/stream1", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: east, source: "rtsp://192.168.2.11/stream1", calibration: ../../rigs/calib/pool_right.yaml}
onboard_cameras:
  - {camera: front, source: "udpsrc port=5600 caps=application/x-rtp ! rtph264depay ! avdec_h264 ! videoconvert ! appsink", latency_ms: 250}
