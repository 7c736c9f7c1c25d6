# expect: 10:5 variants[0]: a variant changes the `policy`, the objects (`categories`), or both
name: sorting_case
kind: evaluate
task: ../../tasks/trash_sorting.yaml
episodes: 2
seed: 1
store: ../../runs/aquabot.db
params: {surge: 1.0}
variants:
  - {name: same}
