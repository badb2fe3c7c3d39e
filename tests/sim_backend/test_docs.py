"""The Python examples of docs/simulator.md run as written."""

from __future__ import annotations

import re
from pathlib import Path

from motiond.sim_backend import ServoSpec

DOC = Path(__file__).resolve().parents[2] / "docs" / "simulator.md"


def test_the_examples_run() -> None:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert len(blocks) >= 3
    namespace: dict[str, object] = {"specs": [ServoSpec(1, "xl330_m288")]}
    for block in blocks:
        exec(compile(block, str(DOC), "exec"), namespace)
    assert namespace["port"].__class__.__name__ == "SimPortHandler"
