"""Network files shipped with motiond: rigs that talk to rigs (docs/networks.md)."""
