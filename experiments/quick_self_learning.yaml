# yaml-language-server: $schema=../schema/experiment.schema.json
# `./run.sh quick`'s self-learning: the protocol of grasping_self_learning_expert (the scripted
# expert, the paper's box and optimiser) cut to 40 trials and a 5 + 5 confirmation, into its own
# store, for a first look at the loop in a few minutes. Not a result: see the full campaign.
name: quick_self_learning
description: A first look at self-learning, 40 trials over the scripted expert.
kind: self_learning
task: ../tasks/grasping.yaml
episodes: 40
seed: 1
store: ../runs/quick/aquabot.db
parameters:
  - {name: surge, low: 0.5, high: 3.0}
  - {name: sway, low: 0.5, high: 3.0}
  - {name: heave, low: 0.5, high: 3.0}
  - {name: yaw, low: 0.5, high: 3.0}
  - {name: pitch, low: 0.5, high: 3.0}
exploration: {initial_random: 20, epsilon: 0.1}
surrogate: {variant: failure_aware}
confirm: {episodes: 5}
