"""voxplore server package."""
