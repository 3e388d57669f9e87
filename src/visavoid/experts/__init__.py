"""Expert drivers: policies that may read simulator truth or the laser."""
