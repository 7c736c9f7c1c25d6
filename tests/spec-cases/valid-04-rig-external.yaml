# expect: ok
# A real pool's rig: an IP camera and a USB camera, each with its surveyed calibration.
name: lab_pool
description: Two pool cameras on the lab's network and USB.
backend: external
localisation: cameras
marker: {id: 7, side_m: 0.2}
pool_cameras:
  - {name: north, source: "rtsp://192.168.2.10/stream1", calibration: ../../rigs/calib/pool_left.yaml}
  - {name: east, source: "0", size: [640, 480], calibration: ../../rigs/calib/pool_right.yaml}
