"""Mechanics: the generic Kane's-method engine (:mod:`.kane`), one linkage's kinematics
(:mod:`.linkage`), the ARIS truth and nonlinear models (:mod:`.plant`), built plants on disk
(:mod:`.plant_cache`), poses and the rattle space (:mod:`.kinematics`)."""
