"""graspjax benchmarks: run as ``python -m benchmarks.<name>``; figures go to benchmarks/results/."""
