"""Stage 1, the model: the hand (:mod:`.hand`), its kinematics (:mod:`.kinematics`), the objects
(:mod:`.objects`) and the postural synergies (:mod:`.synergies`). Thesis ch. 2-3 and 5."""
