# yaml-language-server: $schema=../schema/experiment.schema.json
# Fig. 6: manipulation efficiency vs motor speed for the human-like operator. Every speed
# dimension takes the same gain at each grid point; 10 episodes per point.
name: speed_sweep
description: Completion time and success vs a uniform speed gain (Fig. 6).
kind: sweep
task: ../tasks/grasping.yaml
episodes: 10
seed: 4001
store: ../runs/aquabot.db
grid:
  values: [0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0]
  dimensions: [surge, sway, heave, yaw, pitch]
  mode: tied
