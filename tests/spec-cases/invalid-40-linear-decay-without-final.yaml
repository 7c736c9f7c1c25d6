# expect: 15:59 exploration.schedule: linear_decay needs `epsilon_final`
name: sl_case
description: A linear_decay schedule without epsilon_final.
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
exploration: {initial_random: 20, epsilon: 0.3, schedule: linear_decay}
surrogate: {variant: aquabot, layers: 3, hidden: 512}
