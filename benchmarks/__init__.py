"""`make bench`: speed figures for every stage (printed, never asserted)."""
