"""Benchmarks in three rooms (benchmarks/README.md): ``perf`` (maintained speed benchmarks,
one runner: ``python -m benchmarks.perf``), ``checks`` (correctness tools) and
``investigations`` (dated probes kept beside their notes in docs/notes/, not maintained).

A package so that tests and scripts import them by name (``from benchmarks.checks import
parity``) instead of putting a folder on ``sys.path``. Nothing here is imported by
``harness``."""
