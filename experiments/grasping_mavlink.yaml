# yaml-language-server: $schema=../schema/experiment.schema.json
# Grasping through MAVLink, as on a BlueROV2: start `aquabot sim serve tasks/grasping_mavlink.yaml`
# first (it answers as ArduSub on loopback), then run this. Ten trials at base speed with the
# grasp_at policy, which reads only what a real vehicle and pool report (the IMU, depth, the
# gripper servo, the pool-camera fix). The same experiment in-process, for comparison:
# `experiments/grasping_mavlink_inprocess.yaml`.
name: grasping_mavlink
description: Grasping over MAVLink against the served simulator, 10 trials at base speed.
kind: evaluate
task: ../tasks/grasping_mavlink.yaml
episodes: 10
seed: 2101
store: ../runs/aquabot.db
rig: ../rigs/sim_mavlink.yaml
params: {surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0}
