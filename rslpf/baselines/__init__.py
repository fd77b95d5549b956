"""rslpf.baselines."""
