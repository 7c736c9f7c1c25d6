# expect: 7:6 rig: rig file
name: grasping_cameras_case
kind: evaluate
task: ../../tasks/grasping.yaml
episodes: 2
store: ../../runs/aquabot.db
rig: ../../rigs/nowhere.yaml
