"""Studies over many runs: the paper's experiments and the sweeps that run their cases."""
