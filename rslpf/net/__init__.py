"""rslpf.net."""
