"""voxplore hardware package."""
