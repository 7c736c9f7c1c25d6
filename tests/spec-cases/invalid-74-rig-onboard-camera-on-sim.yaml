# expect: 9:5 onboard_cameras[0]: the simulator renders its own onboard cameras
name: sim_with_a_stream
description: The simulator, given a front camera stream it would never read.
backend: sim
pool_cameras:
  - {name: pool_left, source: sim}
  - {name: pool_right, source: sim}
onboard_cameras:
  - {camera: front, source: "http://127.0.0.1:8090/front.mjpg", latency_ms: 700}
