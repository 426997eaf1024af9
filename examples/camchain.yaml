# A sample Kalibr camchain (synthetic values: the lens of camera.yaml), read by --lens kb:
cam0:
  camera_model: pinhole
  distortion_model: equidistant
  intrinsics: [417.2, 416.9, 642.3, 481.6]
  distortion_coeffs: [0.021, -0.012, 0.0031, -0.0006]
  resolution: [1280, 960]
  rostopic: /cam0/image_raw
