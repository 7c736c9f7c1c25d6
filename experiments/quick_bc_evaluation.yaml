# yaml-language-server: $schema=../schema/experiment.schema.json
# `./run.sh quick`'s evaluation: the small BC policy it trains (10 demonstrations, 2 epochs) at
# base speed on bc_evaluation's first 5 seeds. Too little data and training to grasp well: it
# shows the loop (demonstrations, training, the policy in episodes, the report), not Table I.
name: quick_bc_evaluation
description: A first look at behaviour cloning, the quick policy at base speed.
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 5
seed: 2001
store: ../runs/quick/aquabot.db
policy: {kind: bc, checkpoint: ../runs/quick/grasping.safetensors, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
