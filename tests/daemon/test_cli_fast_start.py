"""``motiond check``, ``trace`` and ``diagram`` start without the daemon (issue 18, point 6).

The oracle is the interpreter's own ``sys.modules`` after the command ran in a fresh process:
none of the daemon's API stack (fastapi, uvicorn, starlette, pydantic), the drivers, the
daemon's control loop or numpy/scipy may be imported for these commands.  Not a timing test:
the start-up time is measured by ``tests/bench/bench_esm.py``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = (
    "fastapi",
    "uvicorn",
    "starlette",
    "pydantic",
    "numpy",
    "scipy",
    "motiond.drivers",
    "motiond.sim_backend",
    "motiond.daemon.api",
    "motiond.daemon.control_loop",
    "motiond.daemon.commands.run",
    "motiond.daemon.rig_loader",
)

PROBE = """
import contextlib, io, json, sys
from motiond.daemon.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    code = main(json.loads(sys.argv[1]))
heavy = json.loads(sys.argv[2])
loaded = sorted(m for m in sys.modules if any(m == h or m.startswith(h + ".") for h in heavy))
print(json.dumps({"code": code, "loaded": loaded, "out": out.getvalue()}))
"""


def probe(argv: list[str]) -> dict[str, object]:
    done = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(argv), json.dumps(HEAVY)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    result: dict[str, object] = json.loads(done.stdout)
    return result


@pytest.mark.parametrize(
    ("argv", "code", "start"),
    [
        (["check", "biped_case1"], 0, "examples/biped_case1.yaml: OK"),
        (["check", "crossing_mutant_skip_wait"], 1, "examples/crossing_mutant_skip_wait.yaml"),
        (["diagram", "crossing", "--format", "dot"], 0, "digraph"),
    ],
)
def test_the_offline_tools_import_neither_the_api_nor_the_drivers(
    argv: list[str], code: int, start: str
) -> None:
    result = probe(argv)
    assert result["code"] == code
    assert str(result["out"]).startswith(start)
    assert result["loaded"] == []


def test_trace_imports_neither_the_api_nor_the_drivers(tmp_path: Path) -> None:
    inputs = tmp_path / "in.yaml"
    inputs.write_text("ticks: 6\nauto_finish: 2\ninputs:\n  - {tick: 2, client: walk}\n")
    result = probe(["trace", "biped_case2", "--inputs", str(inputs)])
    assert result["code"] == 0
    assert "tick 2: trunk=M leg_left=S leg_right=T controller=L3" in str(result["out"])
    assert result["loaded"] == []


def test_the_full_command_line_still_has_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    from motiond.daemon import cli

    with pytest.raises(SystemExit, match=r"^0$") as stop:  # the exit status
        cli.main(["--help"])
    assert stop.value.code == 0
    listing = capsys.readouterr().out
    for command in ("check", "check-config", "diagram", "trace", "run", "sim", "scan", "rigs"):
        assert command in listing
    with pytest.raises(SystemExit, match=r"^0$"):  # the exit status
        cli.main(["--version"])
    assert capsys.readouterr().out.startswith("motiond ")
