"""Correctness tools: byte-identity of runs and observations, backend parity, the bad-input
catalogue, the marl-eval export check and the learning-signal table (benchmarks/checks/README.md)."""
