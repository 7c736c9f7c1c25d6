# yaml-language-server: $schema=../schema/experiment.schema.json
# Table I's decoders: the MLP, Diffusion Policy and ACT, each trained the paper's way (on the 100
# demonstrations alone, no DAgger) for the task's 12 epochs, seed and trunk (run.sh: train --decoder),
# at base speed on bc_evaluation's 20 seeds. Diffusion predicts 16 steps and executes 8 (the
# original's), ACT a 2 s chunk of 20 (the original's 100 at 50 Hz), executed whole or, in
# `act_ensembled`, temporally ensembled (queried every step, k = 0.01). All three press the
# gripper's buttons (logits); decoder_gripper.yaml learns it the paper's way.
name: decoder_comparison
description: MLP, Diffusion Policy and ACT trained on the demonstrations alone, at base speed (Table I).
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 20
seed: 2001
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
variants:
  - {name: mlp, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_demos_mlp.safetensors, action_horizon: 1}}
  - {name: dp, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_demos_diffusion.safetensors, action_horizon: 8}}
  - {name: act, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_demos_act.safetensors, action_horizon: 20}}
  - {name: act_ensembled, policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_demos_act.safetensors, temporal_ensemble: 0.01}}
