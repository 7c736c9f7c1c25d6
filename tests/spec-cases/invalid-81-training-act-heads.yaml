# expect: 34:79 training.act.heads: must divide dim (100), got 8
name: grasping_case
description: ACT heads that do not divide its width.
scene:
  pool: {size_m: [4.0, 4.0, 1.5]}
  robot_start:
    region: {min: [-0.3, -0.3, 0.4], max: [0.3, 0.3, 0.6]}
    yaw_deg: [-20, 20]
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
training: {encoder_width: 16, image: 96, decoder: act, act: {dim: 100, heads: 8}}
