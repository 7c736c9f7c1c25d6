# expect: 9:47 source.pick: expected one of: best_trial, surrogate
name: transfer_bad_pick
description: A transfer whose source pick is misspelt.
kind: transfer
task: ../../tasks/grasping.yaml
episodes: 10
seed: 5001
store: ../../runs/aquabot.db
source: {study: grasping_self_learning, pick: luckiest}
tasks: [../../tasks/trash_sorting.yaml]
