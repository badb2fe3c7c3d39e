"""A rig instantiates a behaviour file with its own parameters: ``behaviour: {file: …,
params: {…}}`` — the timers follow the rig's values, and an override that breaks the file's
``assume:`` is refused at load naming both places."""

from __future__ import annotations

import math
import re
import shutil
from importlib import resources
from pathlib import Path

import pytest

from motiond.controllers.config_source import ConfigError
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.rig_loader import load_rig
from tests.daemon.rig_support import CONFIGS

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))


def rig_with(tmp_path: Path, section: str) -> Path:
    """luxo.yaml with its behaviour: section replaced by ``section``; crossing.yaml beside it."""
    text = (CONFIGS / "luxo.yaml").read_text(encoding="utf-8")
    start = text.index("\nbehaviour:\n") + 1
    end = re.search(r"^\S", text[start + 11 :], re.M)
    rest = text[start + 11 + end.start() :] if end else ""
    shutil.copy(EXAMPLES / "crossing.yaml", tmp_path / "crossing.yaml")
    path = tmp_path / "rig.yaml"
    path.write_text(text[:start] + section + rest, encoding="utf-8")
    return path


def test_a_rig_overrides_the_crossing_timing(tmp_path: Path) -> None:
    path = rig_with(tmp_path, "behaviour:\n  file: crossing.yaml\n  params:\n    green: 5 s\n")
    rig = load_rig(path.read_text(encoding="utf-8"), str(path))
    network = load_behaviour(rig).network
    assert network is not None
    assert network.params["green"].value == 5.0
    assert network.params["green"].overridden is not None
    rate = rig.loop.rate
    assert [t.timer_ticks for t in network.transitions[:2]] == [
        math.ceil(1.0 * rate),
        math.ceil(5.0 * rate),
    ]


def test_a_rig_override_breaking_the_assumption_is_refused(tmp_path: Path) -> None:
    path = rig_with(tmp_path, "behaviour:\n  file: crossing.yaml\n  params:\n    yellow: 6 s\n")
    rig_text = path.read_text(encoding="utf-8")
    override_line = rig_text.splitlines().index("    yellow: 6 s") + 1
    overriding = f"yellow = 6 s ({path}:{override_line}, overriding"
    with pytest.raises(ConfigError, match=re.escape(overriding)) as info:
        load_behaviour(load_rig(rig_text, str(path)))
    assert info.value.file.endswith("crossing.yaml")
    assert f"yellow = 6 s ({path}:{override_line}, overriding" in info.value.problem


def test_a_file_behaviour_takes_only_params_beside_it(tmp_path: Path) -> None:
    path = rig_with(tmp_path, "behaviour:\n  file: crossing.yaml\n  machines: {}\n")
    with pytest.raises(ConfigError, match="unknown key 'file' in a behaviour"):
        load_behaviour(load_rig(path.read_text(encoding="utf-8"), str(path)))
    path = rig_with(tmp_path, "behaviour:\n  file: crossing.yaml\n  rate: 5 Hz\n")
    with pytest.raises(ConfigError, match="unknown key 'rate': a behaviour given by file:"):
        load_behaviour(load_rig(path.read_text(encoding="utf-8"), str(path)))
