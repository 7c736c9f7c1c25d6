# expect: 9:113 policy.obs_horizon: must be >= 1, got 0
name: eval_case
description: A BC policy that observes no frames.
kind: evaluate
task: ../../tasks/grasping.yaml
episodes: 20
seed: 2001
store: ../../runs/aquabot.db
policy: {kind: bc, checkpoint: ../../runs/checkpoints/grasping.safetensors, cameras: [top, front], obs_horizon: 0, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
