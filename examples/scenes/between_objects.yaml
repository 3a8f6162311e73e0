# The "between objects" scene of the shared FERL recordings.
objects:
  object1: [-0.6, -0.2, 0.0]
  object2: [-0.2, 0.0, 0.0]
