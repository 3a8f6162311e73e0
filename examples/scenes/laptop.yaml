# The paper's scene for the laptop, proxemics, coffee and table features (shared FERL recordings):
# metres, robot base frame; the table is the plane z = 0 (the `table` feature is the EE height above it).
objects:
  human: [-0.2, -0.5, 0.6]
  laptop: [-0.8, 0.0, 0.0]
