"""Rig configurations shipped with motiond (``motiond --config luxo`` finds ``luxo.yaml``)."""
