# yaml-language-server: $schema=../schema/experiment.schema.json
# Trash sorting with the scripted expert grasping (the human-operator row), 10 episodes per
# category at base speed.
name: sorting_expert_baseline
description: Trash sorting per category, scripted expert grasping at base speed.
kind: evaluate
task: ../tasks/trash_sorting.yaml
episodes: 10
seed: 6101
store: ../runs/aquabot.db
policy: {kind: scripted_expert, skill: grasp}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
variants:
  - {name: toy, categories: [toy]}
  - {name: rock, categories: [rock]}
  - {name: plastic_bag, categories: [plastic_bag]}
