# expect: ../../tasks/grasping_mavlink.yaml:46:14 stages[0].success: gripper_stall reads the jaw opening from the gripper's servo output
name: grasping_on_a_bluerov
description: "The MAVLink grasping task on a vehicle whose gripper reports only its command, so its success cannot be read."
kind: evaluate
task: ../../tasks/grasping_mavlink.yaml
rig: valid-05-rig-mavlink.yaml
episodes: 10
