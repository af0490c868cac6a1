"""Analysis of the nonlinear plant: simulation (:mod:`.simulate`), its Functions compiled to
C (:mod:`.compiled`), exact linearization (:mod:`.linearize`), modal analysis (:mod:`.modes`)."""
