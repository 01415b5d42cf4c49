"""voxplore controller package."""
