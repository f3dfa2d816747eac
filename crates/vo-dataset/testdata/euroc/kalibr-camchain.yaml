# A Kalibr camchain.yaml for the carried EuRoC V1_01_easy frames, written by this project from
# the two EuRoC sensor.yaml files (intrinsics, radial-tangential coefficients, resolution) with
# T_cn_cnm1 = inv(T_BS(cam1)) * T_BS(cam0): the same rig in Kalibr's format, so the Kalibr
# reader can be tested on real images and compared with the EuRoC reader.
cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [0.9999972564778812, 0.0023120671924238864, 0.0003760081024155938, -0.11007380812718678]
  - [-0.0023171357232812354, 0.9998980485066438, 0.014089835846648196, 0.00039912154701414806]
  - [-0.0003433931205241621, -0.01409066845271459, 0.9999006626377283, -0.0008537025033580449]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.28368365, 0.07451284, -0.00010473, -3.555907e-05]
  distortion_model: radtan
  intrinsics: [457.587, 456.134, 379.999, 255.238]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
