# yaml-language-server: $schema=../schema/experiment.schema.json
# The main job's grasping policy fine-tuned by three DAgger rounds in randomised cross currents
# of 0-0.15 m/s (`./run.sh currents`), in a steady 0.15 m/s cross current, on the scripted
# expert's seeds (experiments/grasping_current_expert.yaml), 100 episodes at base speed.
# currents_still_in_current.yaml runs the policy it was fine-tuned from on the same seeds.
name: currents_randomised_in_current
description: The calm-water BC policy fine-tuned in randomised currents, in a 0.15 m/s cross current, base speed, 100 episodes.
kind: evaluate
task: ../tasks/grasping_current.yaml
episodes: 100
seed: 1101
store: ../runs/aquabot.db
policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_current_randomised.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
