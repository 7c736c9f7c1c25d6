# yaml-language-server: $schema=../schema/experiment.schema.json
# The main job's grasping policy fine-tuned in randomised cross currents (`./run.sh currents`)
# back in grasping's calm, on Table I's seeds (bc_evaluation.yaml's 20 are the first of these
# 100), base speed: what the fine-tune costs in calm water, beside currents_still_in_calm.yaml.
name: currents_randomised_in_calm
description: The calm-water BC policy fine-tuned in randomised currents, in calm water, base speed, 100 episodes.
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 100
seed: 2001
store: ../runs/aquabot.db
policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_current_randomised.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
