"""Presentation: matplotlib figures of an outcome (:mod:`.figures`), the environment's ``rgb_array``
frames (:mod:`.frames`), the studies' figures (:mod:`.study_figures`) and rich text tables
(:mod:`.text`). Nothing is imported here, so a text table does not load matplotlib."""
