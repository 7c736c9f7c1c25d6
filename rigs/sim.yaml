# yaml-language-server: $schema=../schema/rig.schema.json
# The simulator's built-in rig, spelled out: the paper's two pool cameras (rendered), the hull's
# ArUco marker, and the cheap emulated fix (ground truth plus 1 cm noise). What an experiment
# without `rig:` gets.
name: sim
description: Simulated pool cameras, emulated localisation.
backend: sim
localisation: emulated
pool_cameras:
  - {name: pool_left, source: sim}
  - {name: pool_right, source: sim}
