# yaml-language-server: $schema=../schema/rig.schema.json
# As sim_cameras, but the localiser uses the calibration a survey found, as on a real rig:
#   aquabot sim survey tasks/grasping.yaml --out runs/survey --views 48
#   aquabot calibrate rig runs/survey/views.yaml --out-dir rigs/calib
name: sim_calibrated
description: Simulated pool cameras, camera localisation with surveyed calibration files.
backend: sim
localisation: cameras
pool_cameras:
  - {name: pool_left, source: sim, calibration: calib/pool_left.yaml}
  - {name: pool_right, source: sim, calibration: calib/pool_right.yaml}
