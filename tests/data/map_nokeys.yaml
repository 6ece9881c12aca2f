image: map_junk.pgm
resolution: 0.05
