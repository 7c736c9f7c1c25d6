# yaml-language-server: $schema=../schema/task.schema.json
# Rescue retrieval: grasp a 6.8 kg humanoid (heavier than the 3.8 kg robot, draggable thanks to
# buoyancy) by its arm and drag it into the rescue area.
name: rescue_retrieval
description: Grasp the humanoid and drag it into the rescue area.
scene:
  pool: {size_m: [4.0, 4.0, 1.5]}
  current: {mean_mps: [0.01, 0.0, 0.0], sigma_mps: 0.01, reversion_per_s: 0.2}
  robot_start:
    region: {min: [-0.6, -0.3, 0.4], max: [-0.2, 0.3, 0.6]}
    yaw_deg: [-20, 20]
  objects:
    - name: humanoid
      kind: humanoid
      shape: cylinder
      size_m: [0.9, 0.16, 0.16]
      grasp_width_m: 0.05
      mass_kg: 6.8
      volume_m3: 0.0064
      color_rgb: [0.85, 0.45, 0.15]
      friction: 0.4
      drag_coefficient: 1.1
      start: {min: [0.4, -0.2, 0.0], max: [0.7, 0.2, 0.0]}
      yaw_deg: [70, 110]
  zones:
    - {name: rescue_area, kind: area, region: {min: [-1.8, -0.6, 0.0], max: [-1.0, 0.6, 0.5]}}
policy: {kind: bc, checkpoint: ../runs/checkpoints/rescue_retrieval.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
reset:
  retries: 2
  steps:
    - {kind: scene_reset}
    - {kind: wait, duration_s: 0.5}
stages:
  - name: grasp
    success: {kind: gripper_stall, hold_s: 1.0}
    timeout_s: 60
  - name: drag
    success: {kind: object_in_region, object: humanoid, zone: rescue_area, hold_s: 1.0, released: false}
    timeout_s: 90
reward: {kind: completion_time, timeout_s: 150, failure_value: 150}
speed: {dimensions: [surge, sway, heave, yaw, pitch], base: 1.0}
safety:
  max_depth_m: 1.45
  geofence: {min: [-1.9, -1.9, 0.0], max: [1.9, 1.9, 1.5]}
# The policy is cloned from the scripted expert (run.sh: demos, training, one DAgger round): it
# lines up in front of the nearer forearm, drives in along it, closes, and backs into the area.
training:
  demonstrator: {kind: scripted_expert, skill: drag, target: humanoid}
  demos: 100
  encoder_width: 16
  image: 96
  epochs: 3
  batch: 32
  lr: 0.001
