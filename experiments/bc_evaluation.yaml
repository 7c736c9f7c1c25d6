# yaml-language-server: $schema=../schema/experiment.schema.json
# Table I: the BC grasping policy at base speed, 20 trials on seeds not used for demonstrations.
name: bc_evaluation
description: BC grasping policy at base speed, success rate and completion time (Table I).
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 20
seed: 2001
store: ../runs/aquabot.db
policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
