# yaml-language-server: $schema=../schema/experiment.schema.json
# The BC policy trained in randomised cross currents (tasks/grasping_current_randomised.yaml) at
# base speed in a steady 0.15 m/s cross current: the scripted expert's seeds
# (experiments/grasping_current_expert.yaml), 20 episodes.
name: current_bc_evaluation
description: BC grasping policy trained in randomised currents, in a 0.15 m/s cross current, base speed.
kind: evaluate
task: ../tasks/grasping_current.yaml
episodes: 20
seed: 1101
store: ../runs/aquabot.db
policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_current_randomised.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
