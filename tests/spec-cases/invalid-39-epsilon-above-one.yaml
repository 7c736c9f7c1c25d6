# expect: 15:44 exploration.epsilon: must be in [0, 1], got 1.5
name: sl_case
description: An exploration probability above 1.
kind: self_learning
task: ../../tasks/grasping.yaml
episodes: 120
seed: 1
store: ../../runs/aquabot.db
parameters:
  - {name: surge, low: 0.5, high: 3.0}
  - {name: sway, low: 0.5, high: 3.0}
  - {name: heave, low: 0.5, high: 3.0}
  - {name: yaw, low: 0.5, high: 3.0}
  - {name: pitch, low: 0.5, high: 3.0}
exploration: {initial_random: 20, epsilon: 1.5, schedule: fixed}
surrogate: {variant: aquabot, layers: 3, hidden: 512}
