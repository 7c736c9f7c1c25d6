# yaml-language-server: $schema=../schema/experiment.schema.json
# The BC policy trained in randomised cross currents on the base grasping task, on Table I's
# seeds (experiments/bc_evaluation.yaml), 20 episodes: what training in currents costs in calm
# water, beside the still-water policy's figure.
name: current_bc_calm
description: BC grasping policy trained in randomised currents, on the base grasping task, base speed.
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 20
seed: 2001
store: ../runs/aquabot.db
policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_current_randomised.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
