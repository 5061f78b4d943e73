"""Stage 3, whole-grasp optimization (thesis ch. 4-7): the problem (:mod:`.problem`), one decode
function per formulation (:mod:`.formulations`), random starts (:mod:`.starts`), independent
checks (:mod:`.checks`), the compiled batched solve (:mod:`.solve`), sweep orchestration
(:mod:`.sweep`, devices in :mod:`.sharding`) and sequential grasp improvement
(:mod:`.improvement`)."""
