# yaml-language-server: $schema=../schema/experiment.schema.json
# The scripted expert at base speed grasping the rock off a 0.3 m ledge, 20 episodes.
name: grasping_ledge_expert
description: Scripted expert grasping a rock off a 0.3 m ledge, base speed.
kind: evaluate
task: ../tasks/grasping_ledge.yaml
episodes: 20
seed: 1201
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
