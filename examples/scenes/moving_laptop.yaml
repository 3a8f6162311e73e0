# The laptop scene with the laptop moved between simulated traces (`ferlctl simulate traces`):
# each trace draws the laptop's x and y uniformly from these ranges; z and the human stay put.
# Every other stage uses `objects` (the laptop at the paper's position, which no trace uses).
objects:
  human: [-0.2, -0.5, 0.6]
  laptop: [-0.8, 0.0, 0.0]
per_trace:
  laptop:
    x: [-0.9, -0.5]
    y: [-0.3, 0.3]
