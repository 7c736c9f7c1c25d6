# yaml-language-server: $schema=../schema/experiment.schema.json
# The scripted expert at base speed in a steady 0.15 m/s cross current, 20 episodes.
name: grasping_current_expert
description: Scripted expert grasping in a 0.15 m/s cross current, base speed.
kind: evaluate
task: ../tasks/grasping_current.yaml
episodes: 20
seed: 1101
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
