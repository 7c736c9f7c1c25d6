# expect: 8:87 policy.cameras[0]: the bc policy reads the `top` camera, which the rig
name: bc_on_the_vehicle
description: "The BC grasping policy sent to a vehicle whose rig streams none of its cameras."
kind: evaluate
task: ../../tasks/grasping_mavlink.yaml
rig: valid-05-rig-mavlink.yaml
episodes: 10
policy: {kind: bc, checkpoint: ../../runs/checkpoints/grasping.safetensors, cameras: [top, front]}
