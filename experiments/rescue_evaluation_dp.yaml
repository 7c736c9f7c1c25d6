# yaml-language-server: $schema=../schema/experiment.schema.json
# Table III's Diffusion Policy row: rescue retrieval with a diffusion policy trained on the rescue
# dataset the MLP's pipeline grew (demonstrations and its DAgger round; run.sh: train --decoder
# diffusion), for the task's epochs, at base speed on rescue_evaluation's 10 seeds.
name: rescue_evaluation_dp
description: Rescue retrieval, Diffusion Policy at base speed (Table III).
kind: evaluate
task: ../tasks/rescue_retrieval.yaml
episodes: 10
seed: 7001
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
policy: {kind: bc, checkpoint: ../runs/checkpoints/rescue_retrieval_diffusion.safetensors, action_horizon: 8}
