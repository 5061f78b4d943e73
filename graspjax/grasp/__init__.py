"""Stage 2, grasp geometry and metrics: contact frames and the grasp matrix (:mod:`.contacts`),
quality metrics (:mod:`.metrics`), non-penetration distances (:mod:`.clearance`) and the
exact-cone grasp-force optimization layer (:mod:`.forces`). Thesis ch. 2-3."""
