# yaml-language-server: $schema=../schema/experiment.schema.json
# Table IV's Diffusion Policy column: the diffusion policy of decoder_comparison (trained on the
# demonstrations alone to predict 16 actions) executing the first 1, 2, 4 or 8 of them before
# observing again; 20 episodes each on the MLP ablation's seeds.
name: action_horizon_ablation_dp
description: Diffusion Policy's completion time and success vs action horizon (Table IV).
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 20
seed: 3001
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
variants:
  - {name: dp_ah1, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_demos_diffusion.safetensors, action_horizon: 1}}
  - {name: dp_ah2, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_demos_diffusion.safetensors, action_horizon: 2}}
  - {name: dp_ah4, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_demos_diffusion.safetensors, action_horizon: 4}}
  - {name: dp_ah8, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_demos_diffusion.safetensors, action_horizon: 8}}
