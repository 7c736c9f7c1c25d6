# yaml-language-server: $schema=../schema/task.schema.json
# Trash sorting: grasp one of 18 objects (3 categories x 6 instances), classify it from the front
# camera while holding it, navigate to its category's bin and release it there.
name: trash_sorting
description: Grasp an object, classify it (toy, rock, plastic bag) and place it in its bin.
scene:
  pool: {size_m: [4.0, 4.0, 1.5]}
  current: {mean_mps: [0.01, 0.0, 0.0], sigma_mps: 0.01, reversion_per_s: 0.2}
  robot_start:
    region: {min: [-0.3, -0.3, 0.4], max: [0.3, 0.3, 0.6]}
    yaw_deg: [-20, 20]
  spawn: one_of
  objects:
    - {name: toy_duck, kind: toy, shape: sphere, size_m: [0.07, 0.07, 0.07], mass_kg: 0.20, volume_m3: 0.00015, color_rgb: [0.95, 0.85, 0.10], start: &spot {min: [0.3, -0.2, 0.0], max: [0.6, 0.2, 0.0]}}
    - {name: toy_car, kind: toy, shape: box, size_m: [0.09, 0.05, 0.04], mass_kg: 0.25, color_rgb: [0.90, 0.15, 0.10], start: *spot}
    - {name: toy_ball, kind: toy, shape: sphere, size_m: [0.06, 0.06, 0.06], mass_kg: 0.15, volume_m3: 0.0001, color_rgb: [0.15, 0.35, 0.90], start: *spot}
    - {name: toy_block, kind: toy, shape: box, size_m: [0.05, 0.05, 0.05], mass_kg: 0.18, color_rgb: [0.20, 0.80, 0.25], start: *spot}
    - {name: toy_ring, kind: toy, shape: cylinder, size_m: [0.03, 0.07, 0.07], mass_kg: 0.12, color_rgb: [0.85, 0.30, 0.80], start: *spot}
    - {name: toy_fish, kind: toy, shape: box, size_m: [0.10, 0.03, 0.05], mass_kg: 0.16, color_rgb: [1.00, 0.55, 0.10], start: *spot}
    - {name: rock_flat, kind: rock, shape: box, size_m: [0.08, 0.07, 0.03], mass_kg: 0.40, color_rgb: [0.50, 0.48, 0.45], start: *spot}
    - {name: rock_round, kind: rock, shape: sphere, size_m: [0.06, 0.06, 0.06], mass_kg: 0.30, color_rgb: [0.40, 0.38, 0.35], start: *spot}
    - {name: rock_long, kind: rock, shape: cylinder, size_m: [0.09, 0.05, 0.05], mass_kg: 0.45, color_rgb: [0.58, 0.52, 0.44], start: *spot}
    - {name: rock_dark, kind: rock, shape: box, size_m: [0.06, 0.06, 0.05], mass_kg: 0.42, color_rgb: [0.22, 0.21, 0.20], start: *spot}
    - {name: rock_small, kind: rock, shape: sphere, size_m: [0.045, 0.045, 0.045], mass_kg: 0.13, color_rgb: [0.62, 0.60, 0.55], start: *spot}
    - {name: rock_red, kind: rock, shape: box, size_m: [0.07, 0.05, 0.05], mass_kg: 0.38, color_rgb: [0.55, 0.33, 0.25], start: *spot}
    - {name: bag_white, kind: plastic_bag, shape: box, size_m: [0.10, 0.08, 0.02], mass_kg: 0.030, volume_m3: 0.000029, color_rgb: [0.92, 0.92, 0.90], drag_coefficient: 2.0, start: *spot}
    - {name: bag_blue, kind: plastic_bag, shape: box, size_m: [0.09, 0.09, 0.02], mass_kg: 0.028, volume_m3: 0.000027, color_rgb: [0.30, 0.50, 0.85], drag_coefficient: 2.0, start: *spot}
    - {name: bag_black, kind: plastic_bag, shape: box, size_m: [0.11, 0.07, 0.02], mass_kg: 0.035, volume_m3: 0.000034, color_rgb: [0.08, 0.08, 0.10], drag_coefficient: 2.0, start: *spot}
    - {name: bag_green, kind: plastic_bag, shape: box, size_m: [0.08, 0.08, 0.03], mass_kg: 0.032, volume_m3: 0.000031, color_rgb: [0.25, 0.60, 0.30], drag_coefficient: 2.0, start: *spot}
    # A clear bag in water shows as a milky sheen. It was drawn in the tiles' own colour
    # ([0.75, 0.80, 0.85] on [0.72, 0.78, 0.82]), which no camera, and so no policy, could find.
    - {name: bag_clear, kind: plastic_bag, shape: box, size_m: [0.12, 0.06, 0.02], mass_kg: 0.025, volume_m3: 0.000024, color_rgb: [0.92, 0.94, 0.96], drag_coefficient: 2.0, start: *spot}
    - {name: bag_red, kind: plastic_bag, shape: box, size_m: [0.09, 0.07, 0.03], mass_kg: 0.030, volume_m3: 0.000029, color_rgb: [0.80, 0.20, 0.20], drag_coefficient: 2.0, start: *spot}
  zones:
    - {name: bin_toy, kind: bin, category: toy, region: {min: [-1.6, 1.0, 0.0], max: [-1.0, 1.6, 0.3]}}
    - {name: bin_rock, kind: bin, category: rock, region: {min: [-0.3, 1.0, 0.0], max: [0.3, 1.6, 0.3]}}
    - {name: bin_plastic_bag, kind: bin, category: plastic_bag, region: {min: [1.0, 1.0, 0.0], max: [1.6, 1.6, 0.3]}}
policy: {kind: bc, checkpoint: ../runs/checkpoints/trash_sorting.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
reset:
  retries: 2
  steps:
    - {kind: scene_reset}
    - {kind: wait, duration_s: 0.5}
stages:
  - name: grasp
    success: {kind: gripper_stall, hold_s: 1.0}
    timeout_s: 60
  - name: classify
    policy: {kind: classifier, checkpoint: ../runs/checkpoints/trash_classifier.safetensors, frames: 5}
    success: {kind: classified}
    timeout_s: 5
  - name: transport
    policy: {kind: navigate, target: bin_for_class, tolerance_m: 0.15, height_m: 0.5}
    # The held object (0.25 m ahead of the hull, in the jaws) must be over the bin, not just the hull.
    success: {kind: object_in_region, zone: bin_for_class, hold_s: 1.0, released: false}
    timeout_s: 60
  - name: place
    policy: {kind: release, duration_s: 1.5}
    success: {kind: sequence, of: [{kind: policy_done}, {kind: object_in_region, zone: bin_for_class, hold_s: 1.0}]}
    timeout_s: 15
reward: {kind: completion_time, timeout_s: 140, failure_value: 140}
speed: {dimensions: [surge, sway, heave, yaw, pitch], base: 1.0}
safety:
  max_depth_m: 1.45
  geofence: {min: [-1.9, -1.9, 0.0], max: [1.9, 1.9, 1.5]}
# The grasp policy is cloned from the scripted expert (run.sh: demos, training, four DAgger rounds)
# at the CPU settings of tasks/grasping.yaml; the other stages have policies of their own.
training:
  demonstrator: {kind: scripted_expert, skill: grasp}
  demos: 150
  encoder_width: 16
  image: 96
  epochs: 10
  batch: 32
  lr: 0.001
