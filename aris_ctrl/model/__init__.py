"""Model data: the validated physical data classes (:mod:`.data`) and the model-file
reader (:mod:`.reader`)."""
