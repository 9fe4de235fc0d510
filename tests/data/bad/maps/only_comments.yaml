# image: tiny.pgm
# resolution: 0.05
