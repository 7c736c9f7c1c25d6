# yaml-language-server: $schema=../schema/experiment.schema.json
# The grasping task localised by the pool cameras, as in the pool: the reset's navigate_to flies
# on fixes from rendered pool views (ArUco, triangulation, IMU fusion) with the surveyed
# calibration files of rigs/sim_calibrated.yaml. The scripted expert at base speed, 10 episodes.
name: grasping_cameras
description: Grasping with pool-camera localisation (calibrated rig), scripted expert at base speed.
kind: evaluate
task: ../tasks/grasping.yaml
episodes: 10
seed: 1101
store: ../runs/aquabot.db
rig: ../rigs/sim_calibrated.yaml
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}
