# yaml-language-server: $schema=../schema/experiment.schema.json
# The scripted expert at base speed grasping a rock released from 0.45 m, against the rock's
# mass, 10 episodes per mass. The rock displaces 0.21 kg of water: at 0.15 kg it floats up out
# of reach, at 0.22 kg it sinks slowly.
name: grasping_high_drop_expert
description: Scripted expert grasping a rock dropped from 0.45 m vs its mass, base speed.
kind: sweep
task: ../tasks/grasping_high_drop.yaml
episodes: 10
seed: 1301
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
grid:
  disturbance: object_mass_kg
  object: rock
  values: [0.15, 0.22, 0.30, 0.45]
