# yaml-language-server: $schema=../schema/experiment.schema.json
# Table V: the speed vector learned on grasping, applied to trash sorting and rescue retrieval,
# against base speed; 10 episodes per task and arm. The vector is the minimum of a surrogate fitted
# to the whole grasping campaign (`pick: surrogate`), not its single fastest trial, which in a
# noisy campaign is a lucky episode as often as a good setting.
name: speed_transfer
description: A learned speed vector carried over to sorting and rescue (Table V).
kind: transfer
task: ../tasks/grasping.yaml
episodes: 10
seed: 5001
store: ../runs/aquabot.db
source: {study: grasping_self_learning, pick: surrogate}
tasks: [../tasks/trash_sorting.yaml, ../tasks/rescue_retrieval.yaml]
