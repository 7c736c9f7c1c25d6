# expect: ok
# Two objects sharing one start region through a YAML anchor and alias, as in trash_sorting.yaml.
name: sorting_anchors
description: Two toys placed in the same start area, defined once with an anchor.
scene:
  pool: {size_m: [4.0, 4.0, 1.5]}
  robot_start:
    region: {min: [-0.3, -0.3, 0.4], max: [0.3, 0.3, 0.6]}
    yaw_deg: [-20, 20]
  spawn: one_of
  objects:
    - {name: toy_duck, kind: toy, shape: sphere, size_m: [0.07, 0.07, 0.07], mass_kg: 0.20, color_rgb: [0.95, 0.85, 0.10], start: &spot {min: [0.3, -0.2, 0.0], max: [0.6, 0.2, 0.0]}}
    - {name: rock_flat, kind: rock, shape: box, size_m: [0.08, 0.07, 0.03], mass_kg: 0.40, color_rgb: [0.50, 0.48, 0.45], start: *spot}
  zones:
    - {name: bin_toy, kind: bin, category: toy, region: &bin {min: [-1.6, 1.0, 0.0], max: [-1.0, 1.6, 0.3]}}
    - {name: bin_rock, kind: bin, category: rock, region: {min: [-0.3, 1.0, 0.0], max: [0.3, 1.6, 0.3]}}
policy: &expert {kind: scripted_expert, skill: grasp}
reset:
  steps:
    - {kind: scene_reset}
    - &settle {kind: wait, duration_s: 0.5}
    - *settle
stages:
  - name: grasp
    policy: *expert
    success: &stall {kind: gripper_stall, hold_s: 1.0}
    timeout_s: 60
  - name: transport
    policy: {kind: navigate, target: bin_for_class, tolerance_m: 0.15, height_m: 0.5}
    success: {kind: robot_in_region, zone: bin_for_class, margin_m: 0.15, hold_s: 0.5}
    timeout_s: 60
  - name: place
    policy: {kind: release, duration_s: 1.5}
    success: {kind: sequence, of: [{kind: policy_done}, {kind: object_in_region, zone: bin_for_class, hold_s: 1.0}]}
    timeout_s: 15
reward: {kind: completion_time, timeout_s: 140, failure_value: 140}
