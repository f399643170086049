type: checkerboard
cols: 9
rows: 6
square_size: 0.04
