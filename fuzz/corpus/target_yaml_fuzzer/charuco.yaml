target_type: charuco
squaresX: 5
squaresY: 7
squareSizeMeters: 0.04
markerSizeMeters: 0.02
dictionary: DICT_6X6_250
legacyPattern: false
