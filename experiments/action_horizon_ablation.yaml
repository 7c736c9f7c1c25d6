# yaml-language-server: $schema=../schema/experiment.schema.json
# Table IV: one BC grasping policy trained to predict 8 actions (run.sh: train --action-horizon 8),
# executing the first 1, 2, 4 or 8 of them before observing again; 20 episodes each.
name: action_horizon_ablation
description: Completion time and success vs action horizon (Table IV).
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 20
seed: 3001
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
variants:
  - {name: ah1, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_ah8.safetensors, action_horizon: 1}}
  - {name: ah2, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_ah8.safetensors, action_horizon: 2}}
  - {name: ah4, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_ah8.safetensors, action_horizon: 4}}
  - {name: ah8, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_ah8.safetensors, action_horizon: 8}}
