# yaml-language-server: $schema=../schema/rig.schema.json
# The simulator as a real vehicle: `aquabot sim serve tasks/grasping_mavlink.yaml` on this machine
# sends MAVLink to 14550 (as a BlueROV2 sends to its topside) and serves its pool cameras as MJPEG
# on 8090. The engine drives it as it would a BlueROV2: MANUAL_CONTROL, the gripper on buttons 9
# and 10, the fix localised here from the two streams with the surveyed calibration files.
name: sim_mavlink
description: The simulated ROV behind MAVLink, pool cameras over HTTP, camera localisation.
backend: mavlink
localisation: cameras
marker: {id: 0, side_m: 0.30, centre_body_m: [0.0, 0.0, 0.072]}
pool_depth_m: 1.5
mavlink:
  url: "udpin:127.0.0.1:14550"
  mode: manual
  # sim serve reports its jaws' position on the gripper's servo channel (ArduSub reports the command).
  gripper: {open_button: 9, close_button: 10, servo_channel: 9, position_feedback: true}
  depth: scaled_pressure2
pool_cameras:
  - {name: pool_left, source: "http://127.0.0.1:8090/pool_left.mjpg", calibration: calib/pool_left.yaml}
  - {name: pool_right, source: "http://127.0.0.1:8090/pool_right.mjpg", calibration: calib/pool_right.yaml}
