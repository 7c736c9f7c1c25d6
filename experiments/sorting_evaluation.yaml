# yaml-language-server: $schema=../schema/experiment.schema.json
# Table II: trash sorting with the BC grasp policy at base speed, 10 episodes per category (each
# variant keeps only that category's six objects; every episode draws one of them).
name: sorting_evaluation
description: Trash sorting per category, BC grasp policy at base speed (Table II).
kind: evaluate
task: ../tasks/trash_sorting.yaml
episodes: 10
seed: 6001
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
variants:
  - {name: toy, categories: [toy]}
  - {name: rock, categories: [rock]}
  - {name: plastic_bag, categories: [plastic_bag]}
