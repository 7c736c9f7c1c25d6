# expect: 10:14 exploration: `exploration` applies to kind self_learning only
name: eval_case
description: Exploration applies to self_learning only.
kind: evaluate
task: ../../tasks/grasping.yaml
episodes: 20
seed: 2001
store: ../../runs/aquabot.db
policy: {kind: bc, checkpoint: ../../runs/checkpoints/grasping.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
exploration: {initial_random: 20, epsilon: 0.1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
