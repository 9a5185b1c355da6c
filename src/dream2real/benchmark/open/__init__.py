"""The open benchmark suite (EVALUATION CODE): generated scenes and instructions, judged by physics.

``scenes`` draws a scene from a seed, ``episodes`` words achievable goals for it (``naming`` names
objects, ``witness`` proves a goal achievable), ``suite`` writes the dev and test splits as scene
and task files, ``physics`` and ``judge`` settle the moved object and test the predicate, and
``report`` writes the per-category tables. Nothing in the pipeline that decides what the robot does
may import this package. See docs/BENCHMARK.md.
"""
