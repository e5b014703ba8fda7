target_type: checkerboard
targetCols: 9
targetRows: 6
rowSpacingMeters: 0.029999999999999999
colSpacingMeters: 0.029999999999999999
