# expect: 11:32 variants[0].categories[0]: no object of category `glass`
name: sorting_case
kind: evaluate
task: ../../tasks/trash_sorting.yaml
episodes: 2
seed: 1
store: ../../runs/aquabot.db
policy: {kind: scripted_expert, skill: grasp}
params: {surge: 1.0}
variants:
  - {name: glass, categories: [glass]}
