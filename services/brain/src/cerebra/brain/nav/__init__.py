"""The nav backend's parts: scan context, occupancy map, grid search, frontiers, target memory, path following."""
