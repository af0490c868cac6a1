"""Input/output: linear models to .mat/.npz (:mod:`.export`), gain files (:mod:`.gains`), a
discrete controller as standalone C (:mod:`.controller_c`)."""
