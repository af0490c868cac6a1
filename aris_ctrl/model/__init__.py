"""Model data: the validated physical data classes and the model-file reader."""
