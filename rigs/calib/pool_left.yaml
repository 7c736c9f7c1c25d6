%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 4.1703211930918582e+02, 0., 3.1950000000000000e+02, 0.,
       4.1703211930918582e+02, 2.3950000000000000e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
camera_name: pool_left
rvec: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 1.5900172721278816e+00, -1.5896856622730926e+00,
       9.0897474182361226e-01 ]
tvec: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -1.1455519760782563e-04, 2.6038462487230352e-01,
       2.4148409554844714e+00 ]
rig_rms_px: 1.1496697977100754e+00
rig_points: 96
rig_views: 24
