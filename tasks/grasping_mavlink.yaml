# yaml-language-server: $schema=../schema/task.schema.json
# Rock grasping as a real vehicle can run it: nothing is placed by the simulator. A person hands
# the robot the rock once (`held_at_start`); each reset makes sure the jaws hold it (grasping it
# again where it lies if a trial left it there), flies to a fixed pose on the pool-camera fix,
# opens the jaws there (the rock falls to the floor below them), backs off; the `grasp_at`
# policy then grasps where the rock fell, from the fix alone. Success is the gripper stalling on
# the rock, read from the gripper servo's output. Runs on `rigs/sim_mavlink.yaml` against
# `aquabot sim serve`, or in-process on `rigs/sim_cameras.yaml` to compare.
name: grasping_mavlink
description: Grasp a rock where the reset released it, with what a real vehicle reports.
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
  held_at_start: rock
# The reset holds (0, 0, 0.25) facing +x to within 3 cm and opens the jaws: the rock lands at
# about (0.18-0.21, 0, 0.025) (the vehicle rises and pitches as it lets go); the jaws close on it
# with their centre 5 cm up (their lower edge just clear of the floor).
policy:
  kind: grasp_at
  position_m: [0.19, 0.0, 0.05]
  tolerance_m: 0.015
  hover_m: 0.15
  max_command: 0.4
reset:
  retries: 2
  steps:
    # Nobody puts the rock back after a trial that did not grasp it: grasp it again first (at
    # base speed, where the rock lies), and if that fails too, ask the person at the terminal.
    - {kind: regrasp, attempts: 2, timeout_s: 60, then: ask}
    - {kind: navigate_to, position_m: [0.0, 0.0, 0.25], yaw_deg: 0, yaw_tolerance_deg: 5, tolerance_m: 0.03, timeout_s: 40}
    - {kind: release, duration_s: 1.0}
    - {kind: back_off, velocity: {surge: -0.5, heave: 0.5}, duration_s: 2.0}
stages:
  - name: grasp
    success: {kind: gripper_stall, hold_s: 1.0, closed_below: 0.05, moving_above: 0.05}
    timeout_s: 60
reward: {kind: completion_time, timeout_s: 60, failure_value: 60}
speed:
  dimensions: [surge, sway, heave, yaw]
  base: 1.0
safety:
  max_depth_m: 1.45
  geofence: {min: [-1.9, -1.9, 0.0], max: [1.9, 1.9, 1.5]}
  thrust_cap: 1.0
