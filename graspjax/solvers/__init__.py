"""The numerical solvers the stages share: the batched augmented Lagrangian
(:mod:`.augmented_lagrangian`), the second-order-cone interior point method (:mod:`.socp`) and
dense small-matrix linear algebra (:mod:`.linalg`)."""
