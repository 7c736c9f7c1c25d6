# expect: 15:12 parameters[5].name: `roll` is not a speed dimension of task `grasping`
name: sl_case
description: Roll is an axis, but not a speed dimension of the grasping task.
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
  - {name: roll, low: 0.5, high: 3.0}
exploration: {initial_random: 20, epsilon: 0.1, schedule: fixed}
surrogate: {variant: aquabot, layers: 3, hidden: 512}
