# expect: 29:63 stages[1].success.zone: no zone named `rescue_zone` in the scene
name: rescue_case
description: A detector naming a zone the scene lacks.
scene:
  pool: {size_m: [4.0, 4.0, 1.5]}
  robot_start:
    region: {min: [-0.6, -0.3, 0.4], max: [-0.2, 0.3, 0.6]}
  objects:
    - name: humanoid
      kind: humanoid
      shape: cylinder
      size_m: [0.16, 0.16, 0.9]
      mass_kg: 6.8
      volume_m3: 0.0064
      color_rgb: [0.85, 0.45, 0.15]
      start: {min: [0.4, -0.2, 0.0], max: [0.7, 0.2, 0.0]}
  zones:
    - {name: rescue_area, kind: area, region: {min: [-1.8, -0.6, 0.0], max: [-1.0, 0.6, 0.5]}}
policy: {kind: bc, checkpoint: ../../runs/checkpoints/rescue_retrieval.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
reset:
  steps:
    - {kind: scene_reset}
    - {kind: wait, duration_s: 0.5}
stages:
  - name: grasp
    success: {kind: gripper_stall, hold_s: 1.0}
    timeout_s: 60
  - name: drag
    success: {kind: object_in_region, object: humanoid, zone: rescue_zone, hold_s: 1.0, released: false}
    timeout_s: 90
reward: {kind: completion_time, timeout_s: 150, failure_value: 150}
