# expect: 13:12 parameters[3].name: unknown kind `thrust`
name: sl_case
description: A parameter named after no axis (thrust).
kind: self_learning
task: ../../tasks/grasping.yaml
episodes: 120
seed: 1
store: ../../runs/aquabot.db
parameters:
  - {name: surge, low: 0.5, high: 3.0}
  - {name: sway, low: 0.5, high: 3.0}
  - {name: heave, low: 0.5, high: 3.0}
  - {name: thrust, low: 0.5, high: 3.0}
  - {name: pitch, low: 0.5, high: 3.0}
exploration: {initial_random: 20, epsilon: 0.1, schedule: fixed}
surrogate: {variant: aquabot, layers: 3, hidden: 512}
