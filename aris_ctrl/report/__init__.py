"""Reports: the design report folder (:mod:`.report`) and the matplotlib views (:mod:`.views`)."""
