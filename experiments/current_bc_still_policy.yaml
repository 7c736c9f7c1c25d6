# yaml-language-server: $schema=../schema/experiment.schema.json
# The BC policy the main job trains in grasping's calm (runs/checkpoints/grasping.safetensors)
# at base speed in a steady 0.15 m/s cross current, on the expert's seeds: what a policy that
# never saw a current does in one, beside experiments/current_bc_evaluation.yaml.
name: current_bc_still_policy
description: The still-water BC grasping policy (run.sh's) in a 0.15 m/s cross current, base speed.
kind: evaluate
task: ../tasks/grasping_current.yaml
episodes: 20
seed: 1101
store: ../runs/aquabot.db
policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
