# yaml-language-server: $schema=../schema/experiment.schema.json
# Table V: the best speed vector learned on grasping, applied to trash sorting and rescue
# retrieval, against base speed; 10 episodes per task and arm.
name: speed_transfer
description: A learned speed vector carried over to sorting and rescue (Table V).
kind: transfer
task: ../tasks/grasping.yaml
episodes: 10
seed: 5001
store: ../runs/aquabot.db
source: {study: grasping_self_learning}
tasks: [../tasks/trash_sorting.yaml, ../tasks/rescue_retrieval.yaml]
