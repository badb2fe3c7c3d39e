"""Control tables kept as data (JSON), read by :mod:`motiond.sim_backend.models`."""
