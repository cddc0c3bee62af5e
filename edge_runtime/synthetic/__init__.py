"""Synthetic scenes and a colour-threshold model bundle, for tests and benchmarks."""
