# yaml-language-server: $schema=../schema/experiment.schema.json
# The paper's gripper (Table I's DP row): the diffusion policy of decoder_comparison trained with the
# gripper as two more continuous components, diffused with the rest, instead of buttons
# (run.sh: train --decoder diffusion --gripper continuous), on the same demonstrations, epochs and
# seeds. The paper found the gripper to be where DP fails; this row says whether it is here.
name: decoder_gripper
description: Diffusion Policy with a continuous gripper, as in the paper, at base speed (Table I).
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 20
seed: 2001
store: ../runs/aquabot.db
policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping_demos_diffusion_continuous.safetensors, action_horizon: 8}
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
