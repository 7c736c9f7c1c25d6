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
camera_name: pool_right
rvec: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 2.1036942365266786e+00, 1.0128787001236744e-03,
       -8.8660551703733151e-04 ]
tvec: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 8.0058917919819837e-04, 2.5970774353551329e-01,
       2.4165578680865329e+00 ]
rig_rms_px: 1.1116548729374502e+00
rig_points: 64
rig_views: 16
