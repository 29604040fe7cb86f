"""FollowNet-bench command-line tools: evaluation, metrics, tables, figures and speed benchmarks."""
