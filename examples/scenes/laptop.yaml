# The paper's scene for the laptop/proxemics/coffee features (shared FERL recordings): metres, base frame.
objects:
  human: [-0.2, -0.5, 0.6]
  laptop: [-0.8, 0.0, 0.0]
