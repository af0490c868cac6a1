"""Controller design: design files, the generalized plant, synthesis, validation."""
