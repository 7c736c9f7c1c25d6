# expect: 20:17 training.demonstrator: must be a `scripted_expert`, got `navigate`
name: sorting_case
description: A demonstrator that cannot demonstrate.
scene:
  pool: {size_m: [4.0, 4.0, 1.5]}
  robot_start:
    region: {min: [-0.3, -0.3, 0.4], max: [0.3, 0.3, 0.6]}
    yaw_deg: [-20, 20]
  objects:
    - {name: rock, kind: rock, shape: box, size_m: [0.08, 0.07, 0.03], mass_kg: 0.40, color_rgb: [0.50, 0.48, 0.45], start: {min: [0.3, -0.2, 0.0], max: [0.6, 0.2, 0.0]}}
  zones:
    - {name: bin_rock, kind: bin, category: rock, region: {min: [-0.3, 1.0, 0.0], max: [0.3, 1.6, 0.3]}}
policy: {kind: scripted_expert, skill: grasp}
stages:
  - name: grasp
    success: {kind: gripper_stall, hold_s: 1.0}
    timeout_s: 60
reward: {kind: completion_time, timeout_s: 60, failure_value: 60}
training:
  demonstrator: {kind: navigate, target: bin_rock}
