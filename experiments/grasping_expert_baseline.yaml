# yaml-language-server: $schema=../schema/experiment.schema.json
# The "human operator" row: the scripted expert at base speed, 10 episodes.
name: grasping_expert_baseline
description: Scripted expert at base speed (the human-operator baseline of Fig. 5).
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 10
seed: 1001
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
