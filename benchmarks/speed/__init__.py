"""Speed benchmarks, each printing ratios against a reference timed in the same run.

``python -m benchmarks.speed.env_speed``, ``.controller_speed``, ``.sets_speed``,
``.benchmark_speed`` (the success map end to end, 1 against 2 workers).
"""
