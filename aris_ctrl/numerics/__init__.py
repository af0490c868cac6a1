"""Numerics, with nothing ARIS-specific: compile a CasADi Function to C (:mod:`.codegen`),
the cache folder and entries of serialized Functions (:mod:`.cache`)."""
