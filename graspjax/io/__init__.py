"""Host-side input and output: atomic files and digests (:mod:`.files`, a leaf that imports
nothing from the package), configurations (:mod:`.config`), checkpoints (:mod:`.checkpoint`),
sweep results (:mod:`.results`), plots and renders (:mod:`.plots`) and the on-disk trace cache
(:mod:`.trace_cache`)."""
