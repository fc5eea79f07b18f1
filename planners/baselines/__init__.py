"""Reference implementations the benchmarks compare with (not used by the mechanism)."""
