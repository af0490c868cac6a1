"""Numerics: compile a CasADi Function to C; the on-disk model cache."""
