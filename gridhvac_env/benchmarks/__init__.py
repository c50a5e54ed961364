"""Speed benchmarks behind `gridhvac bench NAME` (never timed unit tests).

Each module here exposes ``add_arguments(parser)`` and ``run(args) -> dict`` (the JSON the
command prints).
"""
