"""Mechanics: the generic Kane's-method engine, linkage kinematics, the ARIS plant."""
