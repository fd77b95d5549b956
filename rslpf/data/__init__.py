"""rslpf.data."""
