%YAML 1.2
---
# a sample fisheye calibration (synthetic values: 1280 x 960, about 175 deg across the width); read by --lens kb:
image_width: 1280
image_height: 960
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 417.19999999999999, 0., 642.29999999999995, 0.,
       416.89999999999998, 481.60000000000002, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ 0.021000000000000001, -0.012, 0.0030999999999999999,
       -0.00059999999999999995 ]
distortion_model: fisheye
