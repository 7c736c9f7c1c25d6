# yaml-language-server: $schema=../schema/experiment.schema.json
# The main job's grasping policy in grasping's calm, on Table I's seeds (bc_evaluation.yaml's
# 20 are the first of these 100), base speed: the calm-water figure that
# currents_randomised_in_calm.yaml is held against, on the same seeds.
name: currents_still_in_calm
description: The calm-water BC policy, in calm water, base speed, 100 episodes.
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 100
seed: 2001
store: ../runs/aquabot.db
policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
