"""Rig configs of the shipped mutant networks (small rigs: the behaviour is what is tested)."""
