# expect: 4:10 backend: `backend: mavlink` needs a `mavlink:` section
name: no_link
description: A MAVLink rig that forgot to say where the vehicle is.
backend: mavlink
localisation: cameras
pool_cameras:
  - {name: north, source: "rtsp://192.168.2.10/stream1", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: east, source: "rtsp://192.168.2.11/stream1", calibration: ../../rigs/calib/pool_right.yaml}
