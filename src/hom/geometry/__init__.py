"""Contact geometry of bodies as Drake sees it: shape meshes, convex hulls, even remeshing."""
