"""Objects the hand manipulates: the cylinder (experiments 1-3) and, later, a screwdriver."""
