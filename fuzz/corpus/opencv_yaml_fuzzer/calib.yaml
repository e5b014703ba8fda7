%YAML:1.0
---
calibration_time: "2026-12-21T21:25:59Z"
image_width: 320
image_height: 240
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 2.5013371128367402e+02, 0., 1.5931565298898556e+02, 0.,
       2.5014070859726715e+02, 1.1940297739105800e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -1.2288777378894769e-01, 5.5050532530739431e-02,
       1.0726062584203793e-04, -7.1226811254002234e-05,
       -6.6020601563575920e-02 ]
avg_reprojection_error: 2.2802774657403820e-02
distortion_model: radtan5
parameter_names:
   - fx
   - fy
   - cx
   - cy
   - k1
   - k2
   - p1
   - p2
   - k3
parameter_std: !!opencv-matrix
   rows: 1
   cols: 9
   dt: d
   data: [ 1.4351009136767368e-01, 1.4276228490395976e-01,
       1.2594645909146981e-01, 1.0758184595321053e-01,
       2.1724686671265219e-03, 1.9642714288458939e-02,
       9.5704938340329622e-05, 1.3930626932862818e-04,
       5.2545478074170399e-02 ]
