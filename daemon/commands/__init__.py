"""Sub-commands of ``motiond``: one module per command (or family of commands).

Each module defines ``register(subparsers)``, which adds its parser(s) and sets a ``handler``
default: a function ``(argparse.Namespace) -> int`` returning the exit code.  ``motiond.daemon.cli``
discovers the modules here, so adding a command needs no edit elsewhere.
"""
