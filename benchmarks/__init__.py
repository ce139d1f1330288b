"""
The project's measurements and its fault campaign, one package per job.

Run each script from the repository root as a module, e.g. ``python -m
benchmarks.speed.lockstep``; doc/performance.md lists every one with what it measures.
"""
