# yaml-language-server: $schema=../schema/task.schema.json
# Rock grasping (tasks/grasping.yaml) with a raised drop point: the reset releases the rock from
# 0.45 m above the floor instead of 0.25 m, so it sinks further and lands farther from where it
# was let go, and the policy starts higher above it.
name: grasping_high_drop
description: Grasp a rock released from 0.45 m instead of 0.25 m.
scene:
  pool: {size_m: [4.0, 4.0, 1.5]}
  current: {mean_mps: [0.01, 0.0, 0.0], sigma_mps: 0.01, reversion_per_s: 0.2}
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
policy:
  kind: scripted_expert
  skill: grasp
  target: rock
  cruise_fraction: 0.25
  reaction_delay_s: 0.3
  action_noise: 0.05
reset:
  retries: 2
  steps:
    - {kind: scene_reset, object_in_gripper: rock}
    - {kind: navigate_to, position_m: [0.0, 0.0, 0.45], jitter_m: [0.3, 0.3, 0.0], tolerance_m: 0.1, timeout_s: 30}
    - {kind: release, duration_s: 1.0}
    - {kind: back_off, velocity: {surge: -0.5, heave: 0.5}, duration_s: 2.0}
stages:
  - name: grasp
    success: {kind: gripper_stall, hold_s: 1.0, closed_below: 0.05, moving_above: 0.05}
    timeout_s: 60
reward: {kind: completion_time, timeout_s: 60, failure_value: 60}
speed:
  dimensions: [surge, sway, heave, yaw, pitch]
  base: 1.0
safety:
  max_depth_m: 1.45
  geofence: {min: [-1.9, -1.9, 0.0], max: [1.9, 1.9, 1.5]}
  thrust_cap: 1.0
# Behaviour cloning at the CPU default: a quarter-width ResNet-18 trunk at 96x96 (the paper's
# ResNet-18 at 224x224 is `encoder_width: 64, image: 224`, the defaults), trained in minutes on
# two cores from the scripted expert's demonstrations.
training:
  demos: 100
  encoder_width: 16
  image: 96
  epochs: 12
  batch: 32
  lr: 0.001
