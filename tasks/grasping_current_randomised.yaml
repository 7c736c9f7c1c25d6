# yaml-language-server: $schema=../schema/task.schema.json
# Rock grasping (tasks/grasping.yaml) for a policy that must hold up in moving water: the same
# scene, vehicle and reset, but every demonstration and DAgger episode draws its own steady
# current across the pool (+y, as in tasks/grasping_current.yaml) of 0 to 0.15 m/s
# (`training.randomise`), so the BC policy sees the drift it must correct. The task's own
# episodes run in grasping's calm (a 0.01 m/s drift, here across the pool). Trained and evaluated
# by `./run.sh currents`.
name: grasping_current_randomised
description: Grasp a rock from the pool floor, trained in randomised cross currents of 0-0.15 m/s.
scene:
  pool: {size_m: [4.0, 4.0, 1.5]}
  current: {mean_mps: [0.0, 0.01, 0.0], sigma_mps: 0.01, reversion_per_s: 0.2}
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
    - {kind: navigate_to, position_m: [0.0, 0.0, 0.25], jitter_m: [0.3, 0.3, 0.0], tolerance_m: 0.1, timeout_s: 30}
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
# Behaviour cloning at the CPU default, as tasks/grasping.yaml; each episode's current speed drawn
# uniformly in [0, 0.15] m/s along the scene's current (across the pool).
training:
  demos: 100
  encoder_width: 16
  image: 96
  epochs: 12
  batch: 32
  lr: 0.001
  randomise: {current_mps: [0.0, 0.15]}
