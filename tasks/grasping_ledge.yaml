# yaml-language-server: $schema=../schema/task.schema.json
# Rock grasping off a ledge: the rock rests on the top of a 0.3 m high ledge (a fixed box in the
# scene), placed there by the reset, and the robot, starting above and behind the ledge's edge,
# must grasp it off the top. The ledge holds the rock up and pushes the hull and jaws off it; the
# cameras see it. Otherwise the grasping task: success is the gripper stalling on the rock.
name: grasping_ledge
description: Grasp a rock resting on a 0.3 m ledge.
scene:
  pool: {size_m: [4.0, 4.0, 1.5]}
  current: {mean_mps: [0.01, 0.0, 0.0], sigma_mps: 0.01, reversion_per_s: 0.2}
  robot_start:
    region: {min: [-0.4, -0.3, 0.55], max: [0.0, 0.3, 0.75]}
    yaw_deg: [-20, 20]
  structures:
    - {name: ledge, shape: box, center_m: [0.7, 0.0, 0.15], size_m: [0.8, 1.2, 0.3]}
  objects:
    - name: rock
      kind: rock
      shape: box
      size_m: [0.07, 0.06, 0.05]
      mass_kg: 0.45
      color_rgb: [0.55, 0.50, 0.42]
      # z 0: resting on whatever is under it, here the ledge's top.
      start: {min: [0.55, -0.2, 0.0], max: [0.75, 0.2, 0.0]}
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
    - {kind: scene_reset}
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
