# yaml-language-server: $schema=../schema/experiment.schema.json
# Table II's Diffusion Policy row: trash sorting with a diffusion grasp policy trained on the
# sorting dataset the MLP's pipeline grew (its demonstrations and DAgger rounds, labels by the
# expert; run.sh: train --decoder diffusion), for the task's epochs, at base speed; 10 episodes per
# category on sorting_evaluation's seeds. What differs from the MLP: its DAgger rounds were driven
# by the MLP, not by itself.
name: sorting_evaluation_dp
description: Trash sorting per category, Diffusion Policy grasp at base speed (Table II).
kind: evaluate
task: ../tasks/trash_sorting.yaml
episodes: 10
seed: 6001
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
policy: {kind: bc, checkpoint: ../runs/checkpoints/trash_sorting_diffusion.safetensors, action_horizon: 8}
variants:
  - {name: toy, categories: [toy]}
  - {name: rock, categories: [rock]}
  - {name: plastic_bag, categories: [plastic_bag]}
