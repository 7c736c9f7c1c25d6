# expect: 10:43 scene.structures[0].center_m: [0.7, 0.0, 1.8] is outside the pool (x in [-2, 2], y in [-2, 2], z in [0, 1.5])
name: grasping_case
description: A structure above the water.
scene:
  pool: {size_m: [4.0, 4.0, 1.5]}
  robot_start:
    region: {min: [-0.3, -0.3, 0.4], max: [0.3, 0.3, 0.6]}
    yaw_deg: [-20, 20]
  structures:
    - {name: ledge, shape: box, center_m: [0.7, 0.0, 1.8], size_m: [0.8, 1.2, 0.3]}
  objects:
    - name: rock
      kind: rock
      shape: box
      size_m: [0.07, 0.06, 0.05]
      mass_kg: 0.45
      color_rgb: [0.55, 0.50, 0.42]
      start: {min: [0.3, -0.2, 0.0], max: [0.6, 0.2, 0.0]}
policy: {kind: scripted_expert, skill: grasp, target: rock}
reset:
  retries: 2
  steps:
    - {kind: scene_reset, object_in_gripper: rock}
    - kind: navigate_to
      position_m: [0.0, 0.0, 0.25]
      tolerance_m: 0.05
      timeout_s: 30
    - {kind: release, duration_s: 1.0}
    - {kind: back_off, velocity: {surge: -0.5, heave: 0.5}, duration_s: 2.0}
stages:
  - name: grasp
    success: {kind: gripper_stall, hold_s: 1.0}
    timeout_s: 60
reward: {kind: completion_time, timeout_s: 60, failure_value: 60}
speed: {dimensions: [surge, sway, heave, yaw, pitch], base: 1.0}
safety:
  max_depth_m: 1.45
  geofence: {min: [-1.9, -1.9, 0.0], max: [1.9, 1.9, 1.5]}
  thrust_cap: 1.0
