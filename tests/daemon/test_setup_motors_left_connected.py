"""setup-motors names the servo set up earlier that was left connected (daemon/commands/
setup_motors.py, ``_left_connected``).

Walking README's setup on the simulator, a newcomer plugs in the shoulder at its prompt and
forgets to take the base servo off the chain: both answer, and the refusal listed "ID 1 at
1000000 bit/s; ID 1 at 57600 bit/s" without saying that the first is the base servo, done a
minute ago.  The bench of tests/daemon/test_setup_motors.py (factory XL330s on a simulated line
in virtual time, plugged in as the prompts ask); oracles: what the command prints, the servos'
EEPROM bytes (nothing written) and the progress file.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from motiond.daemon.commands.setup_motors import EXIT_DONE, EXIT_REFUSED, plan
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.rigs import bundled_configs
from tests.daemon.test_setup_motors import Bench, eeprom


@pytest.fixture
def luxo() -> RigConfig:
    return load_rig_file(bundled_configs()["luxo"])


def test_the_base_servo_left_on_the_chain_is_named_with_what_to_do(
    tmp_path: Path, luxo: RigConfig
) -> None:
    bench = Bench(luxo)
    progress = tmp_path / "progress.json"
    code, out = bench.run(progress, steps=plan(luxo)[:1])  # base_yaw only, then a break
    assert code == EXIT_DONE, out
    before = {n: eeprom(s) for n, s in bench.by_name.items()}

    def both(text: str) -> str:
        bench.prompts.append(text)
        bench.plug("base_yaw", "shoulder")  # the shoulder in, the base still on the chain
        return ""

    code, out = bench.run(progress, prompt=both)
    assert code == EXIT_REFUSED
    assert out[0].startswith("base_yaw: set up earlier")
    assert out[1] == (
        "shoulder: refused: bus /dev/ttyUSB0: more than one motor answers: ID 1 at 1000000 "
        "bit/s (dynamixel2, XL330-M288); ID 1 at 57600 bit/s (dynamixel2, XL330-M288). Connect "
        "only the shoulder servo and try again; nothing was written (ID 1 at 1000000 bit/s is "
        "the base_yaw servo, set up earlier: disconnect it)"
    )
    assert {n: eeprom(s) for n, s in bench.by_name.items()} == before
    assert set(json.loads(progress.read_text())["done"]) == {"base_yaw"}


def test_two_new_servos_get_no_such_name(tmp_path: Path, luxo: RigConfig) -> None:
    bench = Bench(luxo)

    def two(text: str) -> str:
        bench.plug("base_yaw", "shoulder")
        return ""

    code, out = bench.run(tmp_path / "progress.json", prompt=two, as_json=True)
    assert code == EXIT_REFUSED
    error = json.loads("\n".join(out))["servos"][0]["error"]
    assert "more than one as ID 1 at 57600 bit/s" in error
    assert error.endswith("nothing was written")  # neither was set up before
