# expect: ../../tasks/grasping.yaml:31:7 reset.steps[0]: scene_reset places objects by magic
name: grasping_on_the_vehicle
description: "The simulator's grasping task sent to a real vehicle, whose scene reset cannot run there."
kind: evaluate
task: ../../tasks/grasping.yaml
rig: valid-05-rig-mavlink.yaml
episodes: 10
