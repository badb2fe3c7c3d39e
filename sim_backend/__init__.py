"""A simulated serial bus: servos that answer byte for byte like the real ones, and the rig's
physics behind them.

It implements the servo side of the wire protocols on its own: it shares no packet code with
``motiond.drivers`` or the vendor SDKs, which are the independent check on it.
"""
