# expect: 10:73 params.roll: `roll` is not a speed dimension of task `grasping`
name: eval_case
description: Evaluate params set roll, which the task does not tune.
kind: evaluate
task: ../../tasks/grasping.yaml
episodes: 20
seed: 2001
store: ../../runs/aquabot.db
policy: {kind: bc, checkpoint: ../../runs/checkpoints/grasping.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0, roll: 1.0}
