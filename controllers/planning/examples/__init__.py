"""Shipped planning scenes (YAML): ``trilha.yaml``, the thesis' TRILHA region (ch. 8, §10.2)."""
