"""Per-robot semantic voxel maps merged into the team's 2D grids, target objects and frontiers."""
