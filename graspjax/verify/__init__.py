"""Stage 4, verification: the MuJoCo model of the hand and grasp scenes (:mod:`.mjcf`), the
batched MJX contact check (:mod:`.mjx_check`, applied to a sweep by :mod:`.contact_check`) and
the physics validation (:mod:`.physics`)."""
