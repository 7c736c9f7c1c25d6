# yaml-language-server: $schema=../schema/experiment.schema.json
# experiments/grasping_mavlink.yaml run in-process on the simulator, with the same task, seeds and
# localisation (the pool cameras rendered, localised with the surveyed calibration files).
name: grasping_mavlink_inprocess
description: The same grasping task and seeds in-process, camera localisation (surveyed calibration).
kind: evaluate
task: ../tasks/grasping_mavlink.yaml
episodes: 10
seed: 2101
store: ../runs/aquabot.db
rig: ../rigs/sim_calibrated.yaml
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0}
