"""Evaluation: the paper's error measures (Sec. 7), experiments, plots and benchmarks."""
