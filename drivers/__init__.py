"""Servo buses through the official SDKs, in SI units, with every servo's health.

This layer imports no other motiond layer; every unit conversion (ticks to radians, raw
current to amperes, …) happens here and nowhere else.
"""
