"""The thesis' behaviours as shipped YAML files (read them with importlib.resources)."""
