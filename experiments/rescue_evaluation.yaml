# yaml-language-server: $schema=../schema/experiment.schema.json
# Table III: rescue retrieval with the BC policy at base speed, 10 episodes on seeds not used
# for its demonstrations.
name: rescue_evaluation
description: Rescue retrieval, BC policy at base speed (Table III).
kind: evaluate
task: ../tasks/rescue_retrieval.yaml
episodes: 10
seed: 7001
store: ../runs/aquabot.db
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
