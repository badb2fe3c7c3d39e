"""Clips shipped with motiond (YAML, see :mod:`motiond.controllers.motion.clip_format`)."""
