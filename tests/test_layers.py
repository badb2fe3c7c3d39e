"""The layer rules of ARCHITECTURE.md, checked by parsing every module's imports.

- ``controllers`` imports no I/O layer (no drivers, simulator, daemon, serial port, socket,
  SDK, web framework, thread or clock);
- ``drivers`` imports no other motiond layer;
- ``sim_backend`` shares no packet code with ``drivers`` (nor with the vendor SDKs, which are
  its independent check: only their ``PortHandler`` may be touched, to inject a port);
- nothing imports ``daemon``, the composition root.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("controllers", "drivers", "sim_backend", "daemon", "configs")

IO_MODULES = {
    "serial", "socket", "select", "selectors", "asyncio", "threading", "multiprocessing",
    "subprocess", "signal", "time", "datetime", "http", "urllib", "fastapi", "starlette",
    "uvicorn", "httpx", "websockets", "dynamixel_sdk", "dynamixel_easy_sdk", "scservo_sdk",
}  # fmt: skip

SDK_PACKAGES = {"dynamixel_sdk", "dynamixel_easy_sdk", "scservo_sdk"}
SDK_PORT_ONLY = {"dynamixel_sdk.port_handler", "scservo_sdk.port_handler"}


@dataclass(frozen=True)
class Import:
    """One imported module (absolute dotted name) and, for ``from`` imports, the names."""

    file: Path
    line: int
    module: str
    names: tuple[str, ...]


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(["motiond", *parts])


def imports_of(path: Path) -> list[Import]:
    """Every import of the module at ``path``, relative imports made absolute."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    here = _module_name(path)
    package = here if path.name == "__init__.py" else here.rsplit(".", 1)[0]
    found: list[Import] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend(Import(path, node.lineno, a.name, ()) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            names = tuple(a.name for a in node.names)
            found.append(Import(path, node.lineno, module, names))
            # ``from motiond import drivers`` imports a layer too.
            found.extend(
                Import(path, node.lineno, f"{module}.{n}", ()) for n in names if module == "motiond"
            )
    return found


def layer_imports(layer: str) -> list[Import]:
    """The imports of every module of ``layer``."""
    return [i for f in sorted((ROOT / layer).rglob("*.py")) for i in imports_of(f)]


def _is(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def violations(layer: str) -> list[str]:
    """The import-rule violations of one layer, each as ``file:line: what``."""
    bad: list[str] = []
    for imp in layer_imports(layer):
        where = f"{imp.file.relative_to(ROOT)}:{imp.line}"
        top = imp.module.split(".")[0]
        if _is(imp.module, "motiond.daemon") and layer != "daemon":
            bad.append(f"{where}: imports {imp.module}; nothing may import the daemon layer")
        if layer == "controllers":
            for other in ("motiond.drivers", "motiond.sim_backend"):
                if _is(imp.module, other):
                    bad.append(f"{where}: controllers import the I/O layer {imp.module}")
            if top in IO_MODULES:
                bad.append(f"{where}: controllers import {imp.module} (I/O or a clock)")
        if layer == "drivers":
            for other in ("motiond.controllers", "motiond.sim_backend"):
                if _is(imp.module, other):
                    bad.append(f"{where}: drivers import another layer, {imp.module}")
        if layer == "sim_backend":
            if _is(imp.module, "motiond.drivers"):
                bad.append(f"{where}: the simulator imports driver code, {imp.module}")
            if top in SDK_PACKAGES:
                port_only = imp.module in SDK_PORT_ONLY or (
                    imp.module in SDK_PACKAGES and set(imp.names) <= {"PortHandler"}
                )
                if not port_only:
                    bad.append(f"{where}: the simulator uses the SDK's packet code, {imp.module}")
    return bad


@pytest.mark.parametrize("layer", LAYERS)
def test_layer_rules_hold(layer: str) -> None:
    assert violations(layer) == []


@pytest.mark.parametrize(
    ("layer", "source", "expected"),
    [
        ("controllers", "from motiond.drivers import bus\n", "I/O layer"),
        ("controllers", "from ...sim_backend import port\n", "I/O layer"),
        ("controllers", "import time\n", "clock"),
        ("drivers", "import motiond.controllers.local\n", "another layer"),
        ("drivers", "from motiond import daemon\n", "daemon layer"),
        ("sim_backend", "from motiond.drivers.dynamixel import codec\n", "driver code"),
        ("sim_backend", "from dynamixel_sdk import Protocol2PacketHandler\n", "packet code"),
        ("sim_backend", "from motiond.daemon.cli import main\n", "daemon layer"),
    ],
)
def test_a_deliberate_violation_is_caught(
    layer: str, source: str, expected: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake_root = tmp_path
    (fake_root / layer / "sub").mkdir(parents=True)
    (fake_root / layer / "__init__.py").write_text("")
    (fake_root / layer / "sub" / "__init__.py").write_text("")
    (fake_root / layer / "sub" / "bad.py").write_text(source)
    monkeypatch.setitem(globals(), "ROOT", fake_root)
    found = violations(layer)
    assert len(found) >= 1
    assert any(expected in v and "bad.py:1" in v for v in found), found


def test_sim_may_inject_a_port_into_the_sdk(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "sim_backend").mkdir()
    (tmp_path / "sim_backend" / "port.py").write_text("from dynamixel_sdk import PortHandler\n")
    monkeypatch.setitem(globals(), "ROOT", tmp_path)
    assert violations("sim_backend") == []
