# expect: 2:1 grid: a sweep needs a `grid
name: sweep_case
description: A sweep that forgot its grid.
kind: sweep
task: ../../tasks/grasping.yaml
episodes: 10
seed: 4001
store: ../../runs/aquabot.db
