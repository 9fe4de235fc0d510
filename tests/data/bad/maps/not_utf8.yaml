image: tinyÿ.pgm
resolution: 0.05
