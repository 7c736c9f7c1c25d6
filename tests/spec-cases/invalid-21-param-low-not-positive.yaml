# expect: 11:23 parameters[1].low: a speed gain must be > 0
name: sl_case
description: A speed gain range starting at 0.
kind: self_learning
task: ../../tasks/grasping.yaml
episodes: 120
seed: 1
store: ../../runs/aquabot.db
parameters:
  - {name: surge, low: 0.5, high: 3.0}
  - {name: sway, low: 0.0, high: 3.0}
  - {name: heave, low: 0.5, high: 3.0}
  - {name: yaw, low: 0.5, high: 3.0}
  - {name: pitch, low: 0.5, high: 3.0}
exploration: {initial_random: 20, epsilon: 0.1, schedule: fixed}
surrogate: {variant: aquabot, layers: 3, hidden: 512}
