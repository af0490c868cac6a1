"""Analysis: simulation, linearization and modal analysis of the plant."""
