# yaml-language-server: $schema=../schema/experiment.schema.json
# The scripted expert at base speed against the speed of a steady cross current (+y), 10
# episodes per value: where station keeping and the grasp give out.
name: grasping_current_sweep
description: Scripted expert grasping vs a steady cross current's speed, base speed.
kind: sweep
task: ../tasks/grasping_current.yaml
episodes: 10
seed: 4101
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
grid:
  disturbance: current_mps
  values: [0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30]
