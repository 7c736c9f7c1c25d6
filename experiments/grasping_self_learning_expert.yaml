# yaml-language-server: $schema=../schema/experiment.schema.json
# The same self-learning protocol over the scripted human-like expert instead of the BC policy:
# runs without a trained checkpoint, so it is the quickest way to see self-learning work.
name: grasping_self_learning_expert
description: Self-learning of the speed vector over the scripted expert.
kind: self_learning
task: ../tasks/grasping.yaml
episodes: 120
seed: 1
store: ../runs/aquabot.db
parameters:
  - {name: surge, low: 0.5, high: 3.0}
  - {name: sway, low: 0.5, high: 3.0}
  - {name: heave, low: 0.5, high: 3.0}
  - {name: yaw, low: 0.5, high: 3.0}
  - {name: pitch, low: 0.5, high: 3.0}
exploration: {initial_random: 20, epsilon: 0.1}
surrogate: {variant: failure_aware}
confirm: {episodes: 20}
