# expect: 6:12 pool_cameras[0].name: the simulator's pool cameras are
name: sim_rig
backend: sim
localisation: cameras
pool_cameras:
  - {name: pool_top, source: sim}
  - {name: pool_right, source: sim}
