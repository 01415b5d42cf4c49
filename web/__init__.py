"""voxplore web package."""
