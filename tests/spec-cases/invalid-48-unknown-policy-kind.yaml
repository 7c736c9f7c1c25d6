# expect: 9:16 policy.kind: unknown kind `diffusion`
name: eval_case
description: A policy kind that does not exist.
kind: evaluate
task: ../../tasks/grasping.yaml
episodes: 20
seed: 2001
store: ../../runs/aquabot.db
policy: {kind: diffusion, checkpoint: ../../runs/checkpoints/grasping.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
