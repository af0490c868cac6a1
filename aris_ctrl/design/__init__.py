"""Controller design: design files (:mod:`.spec`), the method registry (:mod:`.methods`), the
generalized plant (:mod:`.plant`), synthesis (:mod:`.synthesis`), the loop around a
controller (:mod:`.loop`), nonlinear validation (:mod:`.validate`), the ISS requirement
(:mod:`.requirements`), the whole job (:mod:`.job`)."""
