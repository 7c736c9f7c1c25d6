# expect: 6:16 mavlink.url: expected udpin:ADDR:PORT
name: bad_url
description: A MAVLink link with a TCP-style address.
backend: mavlink
localisation: cameras
mavlink: {url: "tcp:192.168.2.2"}
pool_cameras:
  - {name: north, source: "rtsp://192.168.2.10/stream1", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: east, source: "rtsp://192.168.2.11/stream1", calibration: ../../rigs/calib/pool_right.yaml}
