"""Mutation-testing run (issue 20 point 7) over the safety-critical code; prints JSON.

Drives cosmic-ray 8.7 (``pip install -e ".[mutation]"``, or let the script build its own tool
venv) over the daemon's safety, shutdown and fault stages, the ESM checker and the drivers'
tick, recovery, bring-up, wire, unit and stiffness code.  Each mutant is one small edit of the
source (``<`` to ``<=``, ``+`` to ``-``, ``True`` to ``False``, a constant changed, a loop made
to run zero times, ...); a mutant is *killed* when the tests mapped to its module fail on it.

Never in /work/main: the script clones the repository (its committed HEAD, or ``--ref``) into a
work folder, lays ``motiond.<layer>`` over the clone's layer folders with symbolic links (the
package layout of setup.py), and runs the tests there with an interpreter that sees this
interpreter's installed dependencies but not its motiond.  Bytecode is not written
(``PYTHONDONTWRITEBYTECODE``): a mutant of the same size written within the same second as the
previous one would otherwise be hidden behind a stale ``.pyc``.

Every mutant runs single-process under ``nice -n 19``, with ``pytest -x`` over the module's
tests (``TESTS`` below: the fast files that exercise that module, fastest first) and a timeout
of three times the module's baseline run plus 10 s (a timed-out mutant counts as killed: a
hang is noticed).  With ``--sample N`` a seeded random sample of N mutants, stratified per module
(proportional to the module's mutant count, at least ``--min-per-module``), is run instead of
all of them, and the kill rate is given with its 95 % confidence interval (Wilson, pooled; and
the stratified estimate weighted by each module's mutant count).  ``--rounds R`` runs the
sample in R rounds over the modules (each round the next share of every module's seeded
sample), so that a time box cuts every module short by about the same share instead of leaving
the last modules out; a module whose tests fail on the unmutated code is reported not run, and
the others still run.  Survivors triaged by hand as
equivalent (no behaviour can tell them from the code) are listed in ``EQUIVALENT`` with why, and
left out of the rate.  So are, without being run, the mutants of annotations in modules with
``from __future__ import annotations`` (strings never evaluated: ``float | None`` to
``float + None`` changes nothing); they are counted as ``annotation_mutants``.

Run (by hand, never by CI: pytest collects only ``test_*.py``)::

    python tests/bench/mutation_run.py --sample 300 --seed 20 --until 05:10
    python tests/bench/mutation_run.py --modules daemon/safety.py    # every mutant of one file

Figures of the last run: docs/testing.md.
"""

from __future__ import annotations

import argparse
import ast
import atexit
import datetime as dt
import json
import math
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
from pathlib import Path
from typing import Any

COSMIC_RAY = "cosmic-ray==8.7.0"
LAYERS = ("daemon", "controllers", "drivers", "sim_backend", "configs")

# The tests that exercise each mutated module, fastest first (pytest -x stops at the first
# failure, so a killed mutant costs little).  Measured on the 2-core host: each set runs in
# under ~40 s on the unmutated code.
_DAEMON_SAFETY = [
    "tests/daemon/test_mutants_safety_stage.py",
    "tests/daemon/test_safety_derating.py",
    "tests/daemon/test_nan_guard.py",
    "tests/daemon/test_shutdown_after_estop.py",
    "tests/daemon/test_loop_stages.py",
    "tests/daemon/test_brownout.py",
    "tests/daemon/test_torque_off.py",
]
_DAEMON_FAULTS = [
    "tests/daemon/test_mutants_fault_stage.py",
    "tests/daemon/test_mutants_brownout_threshold.py",
    "tests/daemon/test_mutants_servo_actions.py",
    "tests/daemon/test_mutants_loop_faults.py",
    "tests/daemon/test_nan_guard.py",
    "tests/daemon/test_loop_stages.py",
    "tests/daemon/test_ax_alarm_recovery.py",
    "tests/daemon/test_reboot_patience.py",
    "tests/daemon/test_brownout.py",
    "tests/daemon/test_fault_outcomes.py",
]
_ESM = [
    "tests/controllers/esm/test_mutants_explore.py",
    "tests/controllers/esm/test_mutants_compose.py",
    "tests/controllers/esm/test_checker.py",
    "tests/controllers/esm/test_loader.py",
    "tests/controllers/esm/test_engine.py",
    "tests/controllers/esm/test_schema_and_syntax.py",
    "tests/controllers/esm/test_budget.py",
]
TESTS: dict[str, list[str]] = {
    "daemon/safety.py": _DAEMON_SAFETY,
    "daemon/loop_safety.py": _DAEMON_SAFETY,
    "daemon/loop_shutdown.py": [
        "tests/daemon/test_mutants_safety_stage.py",
        "tests/daemon/test_shutdown_after_estop.py",
        "tests/daemon/test_loop_stages.py",
        "tests/daemon/test_nan_guard.py",
        "tests/daemon/test_torque_off.py",
    ],
    "daemon/loop_faults.py": _DAEMON_FAULTS,
    "daemon/loop_servos.py": _DAEMON_FAULTS,
    "controllers/esm/explore.py": _ESM,
    "controllers/esm/compose.py": _ESM,
    "drivers/units.py": [
        "tests/drivers/test_mutants_units.py",
        "tests/drivers/test_units.py",
        "tests/drivers/test_conformance.py",
        "tests/drivers/test_read_state.py",
        "tests/drivers/test_found_state.py",
    ],
    "drivers/stiffness.py": [
        "tests/drivers/test_mutants_stiffness.py",
        "tests/drivers/test_stiffness.py",
        "tests/drivers/test_sts_effort.py",
        "tests/drivers/test_read_state.py",
    ],
    "drivers/wire.py": [
        "tests/drivers/test_mutants_wire.py",
        "tests/drivers/test_late_clock.py",
        "tests/drivers/test_families.py",
        "tests/drivers/test_conformance.py",
        "tests/drivers/test_adapter_echo.py",
        "tests/drivers/test_feetech_sync_read.py",
        "tests/drivers/test_read_state.py",
        "tests/drivers/test_bus_fuzz.py",
    ],
    "drivers/bus_tick.py": [
        "tests/drivers/test_mutants_tick.py",
        "tests/drivers/test_read_state.py",
        "tests/drivers/test_feetech_sync_read.py",
        "tests/drivers/test_sts_effort.py",
        "tests/drivers/test_adapter_echo.py",
        "tests/drivers/test_faults_conformance.py",
    ],
    "drivers/bus_recovery.py": [
        "tests/drivers/test_mutants_recovery.py",
        "tests/drivers/test_ax_recovery.py",
        "tests/drivers/test_faults_conformance.py",
        "tests/daemon/test_reboot_patience.py",
    ],
    "drivers/bus_bring_up.py": [
        "tests/drivers/test_mutants_bring_up.py",
        "tests/drivers/test_indirect_layout.py",
        "tests/drivers/test_modes.py",
        "tests/drivers/test_found_state.py",
        "tests/drivers/test_bringup.py",
        "tests/drivers/test_adapter_echo.py",
    ],
    "drivers/bus_core.py": [
        "tests/drivers/test_mutants_bus_core.py",
        "tests/drivers/test_tick_wire.py",
        "tests/drivers/test_read_state.py",
        "tests/drivers/test_modes.py",
        "tests/drivers/test_found_state.py",
        "tests/drivers/test_bringup.py",
    ],
}

# The second line (``--recheck``): a survivor of the fast set is run again, alone, against
# the wider tests of its layer — the whole fast suite there, not only the files aimed at it.
_DAEMON_WIDE = [
    "tests/daemon/test_mutants_*.py",
    "tests/daemon/test_control_loop.py",
    "tests/daemon/test_nan_guard.py",
    "tests/daemon/test_supply_recovery.py",
    "tests/daemon/test_two_buses.py",
    "tests/daemon/test_runner.py",
    "tests/daemon/test_behaviour_loop.py",
    "tests/daemon/test_exit_signals.py",
    *sorted(set(_DAEMON_SAFETY + _DAEMON_FAULTS)),
]
SECOND_LINE: dict[str, list[str]] = {
    **{m: _DAEMON_WIDE for m in TESTS if m.startswith("daemon/")},
    **{m: ["tests/controllers/esm/test_mutants_*.py", "tests/controllers/esm",
           "tests/controllers/test_hostile_files.py"] for m in TESTS
       if m.startswith("controllers/esm/")},
    **{m: ["tests/drivers/test_mutants_*.py", "tests/drivers/test_tick_wire.py", "tests/drivers"]
       for m in TESTS if m.startswith("drivers/")},
}  # fmt: skip
# (A folder stands for its test_*.py files; a file named twice runs once, where first named:
# the files aimed at survivors come first, so that pytest -x stops early on a killed one.)

# Survivors triaged by hand as equivalent — no behaviour can tell them from the code:
# (module, line, a fragment of the mutated line) -> why.
EQUIVALENT: dict[tuple[str, int, str], str] = {
    ("daemon/safety.py", 69, "nan= -1.0"): (
        "a voltage not read yet (NaN) becomes -1 instead of 0 and is clipped to 0 on the next "
        "line: the same factor"
    ),
    ("daemon/loop_shutdown.py", 59, "s.phase == LoopPhase.ESTOP"): (
        "enum members are singletons: == and is agree"
    ),
    ("daemon/loop_faults.py", 332, "if bits <= 0:"): (
        "bits is an unsigned register value: <= 0 is == 0"
    ),
    # Seed 26 (26a655b), helper E's triage of the ESM checker:
    ("controllers/esm/explore.py", 55, "MAX_CANDIDATE_CACHE = 1 // 16"): (
        "bounds a memo whose misses are recomputed the same way; nothing else reads it: speed only"
    ),
    ("controllers/esm/explore.py", 460, "break"): (
        "apply_step computes every write before the client value is received, and the receive "
        "cannot fail: a step failing for one value fails for all"
    ),
    ("controllers/esm/explore.py", 519, "canon(t2) >= target"): (
        "a sensor's slot belongs to no machine: once the event text matches, canon(t2) equals "
        "the target"
    ),
    ("controllers/esm/explore.py", 950, "or not isinstance(choice, SensorSample)"): (
        "the extra latches are of None (a Rejection is appended) or of a sample already in m1; "
        "the explorer never reads `rejected`"
    ),
    ("controllers/esm/explore.py", 1095, "g.parent.append(not 1)"): (
        "the root's parent is never read (_Render._chain walks parents while j > 0; as :535)"
    ),
    ("controllers/esm/explore.py", 1097, "ex.invariants(g.mems[0], -1, None)"): (
        "a trouble's state is read only by _Render.path, where -1 and 0 give the same empty chain"
    ),
    ("controllers/esm/compose.py", 363, "sends[ -1]"): (
        "an internal channel has exactly one sender machine: any entry names it"
    ),
    ("controllers/esm/compose.py", 418, "and ctype.hi is None"): (
        "every int type has both bounds (the loader refuses an int without a range): each "
        "`is None` is False"
    ),
    ("drivers/wire.py", 824, "out.count is not n"): (
        "the count never exceeds n (_fast_chunks takes only IDs asked and not yet taken) and "
        "both are small interned ints: `is not` is `<` here (seed 26, helper W; as :612)"
    ),
    # Seed 27 (6a95a47), wave-2 helpers' triage:
    ("drivers/wire.py", 304, "len(packet) << 6"): (
        "a successful rxPacket returns exactly Length + 4 bytes: min's second term never "
        "decides (as wire.py:722)"
    ),
    ("drivers/wire.py", 733, "tx = [ 1] * 10"): (
        "the 2.0 ping buffer: the SDK's txPacket writes the header (0-3) and the CRC (8-9), the "
        "wire bytes 4-7; addStuffing reads only the Length and the body"
    ),
    ("daemon/loop_faults.py", 504, "= -1.0"): (
        "a dead store: nothing reads ref_v/ref_a later in the tick, the next tick's motion "
        "stage fills both with 0 first, and every start path refuses the joint meanwhile "
        "(nonfinite_open stays set until the next write guard)"
    ),
    ("daemon/loop_shutdown.py", 106, "s.status <= JointStatus.OK"): (
        "status holds only JointStatus members, 0..5, and OK is 0: <= 0 selects what == 0 does"
    ),
    ("drivers/bus_tick.py", 128, "self._when = [ 1.0] * n"): (
        "the initial request time is never read: _when[i] is read only while _late[i], which "
        "_answered_late sets in the same call that writes _when[i] (seed 26, 26a655b; helper "
        "T's triage)"
    ),
    ("daemon/loop_faults.py", 400, "bits >= INPUT_VOLTAGE_ERROR"): (
        "bits is > 0 here (0 returned the line above): >= differs from != only at bits == 1 "
        "with the supply not back, where on_hardware_error takes the :332 path to "
        "_wait_for_supply, which returns at once for a servo already waiting (seed 26, "
        "26a655b; helper D's triage)"
    ),
    ("daemon/loop_faults.py", 488, 'then >= "torque_off"'): (
        "shutdown.then is 'hold' or 'torque_off' (the loader refuses others): 'hold' sorts "
        "before 'torque_off', so >= is =="
    ),
    ("controllers/esm/explore.py", 182, "key = - 2"): (
        "the cache key of slot None is never read: the cache is consulted for a slot only"
    ),
    ("controllers/esm/explore.py", 513, "break"): (
        "real_successor, a step whose value raised StepError: each value of a step names itself "
        "in its event (a step without a value has the one value None), so no later value of "
        "the same step can match the edge's event — break and continue try the same steps "
        "(line of commit ccf0be7)"
    ),
    ("controllers/esm/explore.py", 535, "g.parent.append(- 0)"): (
        "the root's parent is never read: Paths.path walks parents while j > 0"
    ),
    ("controllers/esm/explore.py", 373, "members[i ^ 1 :]"): (
        "for even i, i ^ 1 == i + 1; for odd i it adds the pair with i - 1 (already recorded "
        "at i - 1, min/max-ordered) and i itself (tb == ta): the same set of choices"
    ),
    ("controllers/esm/compose.py", 266, 'if kind >= "send":'): (
        "kind is 'recv', 'send' or 'event' and 'recv' is handled above: only 'send' sorts >= 'send'"
    ),
    ("controllers/esm/compose.py", 75, "or not isinstance(rconst, bool)"): (
        "unreachable with a non-number: the loader's constant check refuses a received "
        "constant the sender can never send (c?true, c?A on a float) before steps are composed"
    ),
    ("controllers/esm/compose.py", 228, "len(ms) > 0"): (
        "an event of one machine marked shared adds no need (needs() skips its own machine)"
    ),
    ("drivers/bus_bring_up.py", 506, "max( 0, min(127"): (
        "watchdog_period is refused outside 0.02..2.54 s (BusConfig), so round(period / 0.02) "
        "is at least 1 and the lower clamp never acts"
    ),
    ("drivers/bus_tick.py", 624, ""): (
        "_put's 4-byte big-endian branch: no big-endian table (SCS0009's, drivers/tables.py) "
        "has a 4-byte register, so no goal is ever packed here; live again with such a model"
    ),
    ("drivers/bus_tick.py", 625, ""): (
        "_put's 4-byte big-endian branch, its low half: unreachable as line 624 (no 4-byte "
        "register in a big-endian table)"
    ),
    ("drivers/bus_bring_up.py", 447, "if mode == CommandMode.CURRENT_BASED_POSITION:"): (
        "enum members are singletons: == and is agree (CommandMode has no __eq__ of its own)"
    ),
    ("drivers/bus_core.py", 115, ""): (
        "ReadBlock.value's 4-byte big-endian branch: no big-endian table (SCS0009's, "
        "drivers/tables.py) has a 4-byte register, as bus_tick.py:624; live again with such a model"
    ),
    ("drivers/bus_core.py", 78, "max_span: int = 31"): (
        "the default span limit of a read block: the widest block a catalogued model asks for "
        "is 15 bytes (STS3215's state and health; the indirect health block is smaller), so a "
        "limit of 31 or 32 never refuses one"
    ),
    ("drivers/bus_core.py", 78, "max_span: int = 33"): (
        "as the limit 31: no catalogued model's block comes near 32 bytes (15 at most)"
    ),
    ("drivers/wire.py", 840, "end = 6 + total"): (
        "_fast_chunks: chunks start at 8 + k·step (step = length + 4 >= 5) and 7 + total is "
        "8 + n·step, so no chunk starts at 6 + total: the loop `while at < end` takes the "
        "same n chunks with either end"
    ),
    ("drivers/wire.py", 540, "req.length is not length"): (
        "block lengths are at most 32 bytes (bus_core max_span) and CPython interns the ints "
        "-5..256: `is not` and `!=` agree on them"
    ),
    ("drivers/bus_tick.py", 389, "decode_dxl_hardware_error(bits) ^ Fault.HARDWARE_ALERT"): (
        "decode_dxl_hardware_error yields only the five error-bit faults (drivers/faults.py "
        "_DXL_HW), never HARDWARE_ALERT: x ^ ALERT == x | ALERT"
    ),
    ("drivers/bus_tick.py", 429, "decode_dxl_hardware_error(hw) ^ lost"): (
        "lost is TORQUE_LOST or nothing, a flag decode_dxl_hardware_error never yields "
        "(_DXL_HW): x ^ lost == x | lost"
    ),
    ("drivers/bus_core.py", 335, "range( 254)"): (
        "Registers.scan's default ids are never used: its one caller, ServoBus.scan "
        "(servo_bus.py), always passes its own (default range(253); "
        "tests/drivers/test_mutants_bus_core.py checks that one)"
    ),
    ("controllers/esm/explore.py", 403, 'elif inp.kind != "client":'): (
        "AnyExplorer._inputs_of: client and fact inputs are answered from _consumes above, so "
        "below it an input is a client_value (the first branch): neither arm of this test is "
        "reached (kinds: client, client_value, fact; model.InputSpec; line of commit b5c18eb)"
    ),
    ("controllers/esm/explore.py", 666, 'kind >= "client_value"'): (
        "the only input kind sorting after client_value is fact, whose keys are `fault` (a "
        "reserved word no client value may be named) or carry parentheses (finished(m), "
        "fault(j), lost(p)): never a client value's label (line of commit b5c18eb)"
    ),
    ("controllers/esm/compose.py", 227, "if s[ 1] not in outputs"): (
        "the sends on output channels stay in the step's sends as well as in its commands: "
        "needs() asks a partner only on internal channels and the loader refuses a receive "
        "on an output channel, so no partner is sought or found; the command is the same"
    ),
    ("controllers/esm/compose.py", 288, "if len(combos) >= MAX_STEPS:"): (
        "every combination costs a search call and MAX_COMPOSE_SEARCH == MAX_STEPS, so the "
        "call limit trips first; equivalent while MAX_STEPS >= MAX_COMPOSE_SEARCH"
    ),
    # seed 23 (b5c18eb) and seed 24 (f07573f), triaged 21 Dec 2026 evening
    ("controllers/esm/explore.py", 1013, "skipped | 1"): (
        "EngineExplorer._compiled_round, dead code: _round, its one caller, is called only when "
        "no compiled tick is there (the compiled round runs inline in successors); deleted at "
        "b110f92 (line of commit b5c18eb)"
    ),
    ("controllers/esm/explore.py", 1019, "skipped / 1"): (
        "the same dead _compiled_round as line 1013 of b5c18eb (line of commit f07573f)"
    ),
    ("controllers/esm/compose.py", 449, "if send_t is None and recv_t is None:"): (
        "search() keeps only combinations whose every need is met: a member sending on an "
        "internal channel always has its receiver and the reverse, so exactly one side missing "
        "never happens; both missing is the continue just before"
    ),
    ("controllers/esm/explore.py", 317, "[str(c.args[ -1])]"): (
        "ik.stop takes 0 or 1 arguments (transitions.py _command, at load) and the branch runs "
        "only with one: args[-1] is args[0]"
    ),
    ("controllers/esm/explore.py", 351, 'kind <= "fact"'): (
        "client and client-value keys are plain names (the loader's _name): never finished(...) "
        "or failed(...), so _motion_of gives None as for any non-fact"
    ),
    ("controllers/esm/explore.py", 513, "len(self.choices) == MAX_ORDER_CHOICES"): (
        "only _record_choices adds to choices and it returns once the count reaches the limit: "
        "the count never passes it, so == and >= agree"
    ),
    ("controllers/esm/explore.py", 658, '( 1, 0, "")'): (
        "_at is read only by _report, which the compiled tick calls only under watch, and every "
        "caller sets _at before passing watch"
    ),
    ("controllers/esm/explore.py", 742, "~1"): (
        "a sensor sample's arrival number is only tested by sign and used as one dict key all "
        "samples share; no other arrival is negative: -2 acts as -1"
    ),
    ("controllers/esm/explore.py", 814, "and arrival >= 0"): (
        "arrival 0 is always the first choice and `none` is set only after it: at arrival 0 "
        "the condition is false either way"
    ),
    ("controllers/esm/explore.py", 836, "if arrival <= 0:"): (
        "adds sensor samples (-1), which always come last among the choices; none/quiet are "
        "read only for arrival > 0, so nothing reads them after"
    ),
    ("daemon/loop_safety.py", 42, "if ramp != 0.0 else"): (
        "feedforward.ramp comes only from the loader, which requires >= 0 s and refuses "
        "non-finite values: != 0 is > 0"
    ),
    ("daemon/safety.py", 63, "np.clip(out, -1.0, 1.0, out=out)"): (
        "the lower clip acts only below the derating temperature, where the temperature factor "
        "is >= 1 and the final minimum with the voltage factor (<= 1) discards it (brute force: "
        "20 000 random configs and inputs, NaN and inf among them, identical)"
    ),
    ("drivers/bus_core.py", 224, "self.write_address = 1"): (
        "write_address is read only in write_commands, which before configure() fails either "
        "way (refused at HEAD) and after it uses the address configure() set"
    ),
    ("drivers/bus_tick.py", 580, "write_length is not self._param_at[1]"): (
        "the goal span is at most 18 bytes and CPython interns the ints -5..256: `is not` and "
        "`!=` agree (as wire.py:540)"
    ),
    ("drivers/bus_tick.py", 616, "if size < 1:"): (
        "_put's 1-byte branch: no goal register is 1 byte in any catalogued model (the only "
        "one, Feetech Profile Acceleration, has no current-based position mode)"
    ),
    ("drivers/bus_tick.py", 590, "self._param = [ -1] *"): (
        "every entry of the parameter list is written before it is sent (IDs at layout; the "
        "goal registers fill the span, startup.goal_block checks it)"
    ),
    ("drivers/bus_recovery.py", 161, "if limit <= 0:"): (
        "Max Torque is an unsigned register: read_register never returns a negative value"
    ),
    ("drivers/bus_bring_up.py", 387, "first | 2"): (
        "the layout check runs only for models with two firmware tables, the X330s, whose "
        "Indirect Address 1 is at 168: 168 | 2 == 168 + 2"
    ),
    ("drivers/wire.py", 612, "out.count is not len(ids)"): (
        "count <= len(ids) (only asked IDs are taken, once each) and both are small interned "
        "ints: `is not` is `!=`, which is `<` here"
    ),
    ("drivers/wire.py", 661, "is not length"): (
        "the one caller passes a block length <= 32 (bus_core max_span): interned ints, as line 540"
    ),
    ("drivers/wire.py", 722, "len(packet) + 11"): (
        "the SDK's rxPacket succeeds only once it holds Length + 7 bytes and removeStuffing "
        "lowers Length without shortening the list: len - 11 >= Length - 4 always, so the "
        "second term of min never decides"
    ),
    ("drivers/wire.py", 729, "tx[ 7], tx[7]"): (
        "tx starts all zeros, so tx[6] is 0 either way, and the later assignment to tx[7] wins"
    ),
    ("drivers/wire.py", 743, "tx = [ -1] * 14"): (
        "the SDK's txPacket overwrites header bytes 0..3 and CRC bytes 12..13 of the same list "
        "before sending: the packet sent and its echo check are the same"
    ),
    ("drivers/wire.py", 389, "@staticmethod"): (
        "the base class's _param without @staticmethod: every concrete wire overrides it, and a "
        "bare Wire fails in _read_packet/ping before _param is reached"
    ),
    ("drivers/bus_tick.py", 640, ""): (
        "_put's 4-byte big-endian branch, as line 624 of b5c18eb/f07573f (no big-endian table has "
        "a 4-byte register; line of commit 861aa57)"
    ),
    ("drivers/bus_tick.py", 641, ""): (
        "_put's 4-byte big-endian branch, its low half, as line 625 of f07573f (line of commit "
        "861aa57)"
    ),
    # Seed 29 (f345dbb), held out: its survivors triaged after the run (lines of f345dbb).
    ("drivers/wire.py", 680, "else - 0"): (
        "sid is a status packet's ID byte, 0..255: `0 <= sid < 256` always holds, the else never "
        "runs (as :665 of e4ada72, helper W3)"
    ),
    ("drivers/wire.py", 148, "[- 2] * 256"): (
        "a slot is only compared with 0 (take, has, drop) and read for IDs that answered: -1 and "
        "-2 both say 'no slot' (as :148 '~1' of 26a655b, helper W3)"
    ),
    ("drivers/wire.py", 148, "[-1] * 255"): (
        "slots are looked up only for the IDs asked (every stray test, `where[sid] < 0`, comes "
        "first) and BusConfig refuses an ID past 252: index 255 is never used"
    ),
    ("drivers/wire.py", 915, "{n % 2} < 2"): (
        "n = Length - 2 < 0 here, i.e. -1 or -2 (Length is a byte): n % 2 equals n + 2 for both, "
        "the same message"
    ),
    ("daemon/loop_faults.py", 342, "len(h.reboots) == safety.reboot_attempts"): (
        "a reboot is appended only after this check fails, one at a time, and Reset clears the "
        "list: len(reboots) never exceeds reboot_attempts, so >= is =="
    ),
    ("daemon/loop_faults.py", 571, "s.phase == LoopPhase.ESTOP"): (
        "enum members are singletons: == and is agree (as loop_shutdown.py:59)"
    ),
    ("daemon/loop_faults.py", 169, "elif t > s.health[i].rearm_at"): (
        "at t == rearm_at (the settle's end) _after_reboot does nothing: data read by then is "
        "not after the settle (`t - age > settled` fails) and t < rearm_at + REBOOT_TIMEOUT, so "
        "it returns; the next tick calls it either way"
    ),
    ("daemon/loop_faults.py", 347, "if bits <= INPUT_VOLTAGE_ERROR:"): (
        "on_hardware_error is never called with bits 0 (its callers check bits != 0, "
        "_await_supply returns on 0, _after_reboot passes non-zero bits or SILENT_AFTER_REBOOT): "
        "<= 1 is == 1 (helper D3, as :332)"
    ),
    ("daemon/loop_safety.py", 42, "if ramp != 0.0 else 1.0"): (
        "feedforward.ramp is refused below 0 (rig_loader: minimum=0.0): != 0 is > 0"
    ),
    ("daemon/loop_safety.py", 42, "if ramp > 0.0 else 2.0"): (
        "the step is added to a fade clipped to 1.0 at once (np.minimum(fade, 1.0)): a step of 1 "
        "or 2 gives the same fade, 1"
    ),
    ("daemon/loop_shutdown.py", 87, 'if sd.then <= "hold"'): (
        "shutdown.then is 'hold' or 'torque_off' (rig_loader's choice): only 'hold' sorts <= 'hold'"
    ),
    ("controllers/esm/explore.py", 1035, "e._facts[0][ -1]"): (
        "dead code: every fact's arrival is latched beforehand (_latched), so _latch_of never "
        "latches a fact (helper E3, explore.py:1034-1037 of e4ada72)"
    ),
    ("controllers/esm/explore.py", 418, 'elif inp.kind < "client":'): (
        "dead code: _consumes holds every client and fact step, so the client and fact branches "
        "of _inputs_of never run (helper E3, :418-424 of e4ada72)"
    ),
    ("controllers/esm/explore.py", 526, "len(self.choices) is MAX_ORDER_CHOICES"): (
        "choices grow one at a time and the loop below returns once they reach "
        "MAX_ORDER_CHOICES (100, an interned int): len never exceeds it, so >= is == is `is`"
    ),
    ("controllers/esm/explore.py", 540, "if len(self.choices) == MAX_ORDER_CHOICES:"): (
        "checked after each single insertion (and on entry): len never exceeds the cap, >= is =="
    ),
    ("controllers/esm/explore.py", 1122, "if j >= n:"): (
        "j = index.setdefault(key, n): a known key's index is below n, a new one gets n, so "
        "j <= n always and >= is =="
    ),
    ("drivers/wire.py", 408, ""): (
        "the base class's _param without @staticmethod, as line 389 of an older commit: every "
        "concrete wire overrides it, and a bare Wire fails before _param is reached"
    ),
    ("drivers/bus_tick.py", 528, "cur.shape[0] is not n"): (
        "a shape's entries and n are Python ints below 257 (a bus holds at most 253 servos): "
        "interned, so `is not` is !="
    ),
    ("controllers/esm/compose.py", 445, "t.machine is r_m"): (
        "every transition of a machine holds the same int object (machine=machine.index, "
        "transitions.py:374) and r_m is one of them (helper E3, as :445 of e4ada72)"
    ),
    ("drivers/bus_bring_up.py", 380, "if len(variants) != 2:"): (
        "table_variants gives 1 or 2 tables: at most 2 over all 64 models and firmware 0..255 "
        "(checked), so < 2 is != 2"
    ),
    ("daemon/safety.py", 70, "np.clip(vf, -1.0, 1.0"): (
        "a healthy supply's voltage factor above 1 never wins np.minimum with the temperature's, "
        "clipped to [0, 1] so in [floor, 1] (floor <= 1): the same factor"
    ),
    ("drivers/bus_bring_up.py", 298, "if len(modes) != 1:"): (
        "BusConfig refuses a bus with no servos, so len(modes) >= 1 and > 1 is != 1 (helper T3)"
    ),
}

_HELPER = "--_cosmic-ray-db"  # the hidden mode run by the tool interpreter (imports cosmic_ray)


def _db_helper(argv: list[str]) -> None:
    """Read or mark a cosmic-ray session with its own API (run by the tool interpreter)."""
    from cosmic_ray.work_db import WorkDB, use_db  # type: ignore[import-not-found, import-untyped, unused-ignore]
    from cosmic_ray.work_item import WorkerOutcome, WorkResult  # type: ignore[import-not-found, import-untyped, unused-ignore]

    action, db_path = argv[0], argv[1]
    with use_db(db_path, WorkDB.Mode.open) as db:
        if action == "items":
            skipped = {
                item.job_id
                for item, result in db.completed_work_items
                if result.worker_outcome == WorkerOutcome.SKIPPED
            }
            out = [
                {
                    "job": item.job_id,
                    "operator": m.operator_name,
                    "occurrence": m.occurrence,
                    "line": m.start_pos[0],
                    "col": m.start_pos[1],
                    "skipped": item.job_id in skipped,
                }
                for item in db.work_items
                for m in item.mutations
            ]
            print(json.dumps(out))
        elif action == "skip":
            jobs = json.loads(Path(argv[2]).read_text())
            db.set_multiple_results(
                jobs, WorkResult(worker_outcome=WorkerOutcome.SKIPPED, output="not sampled")
            )
        elif action == "results":
            out = []
            for item, result in db.completed_work_items:
                if result.worker_outcome == WorkerOutcome.SKIPPED:
                    continue
                m = item.mutations[0]
                out.append(
                    {
                        "job": item.job_id,
                        "operator": m.operator_name,
                        "line": m.start_pos[0],
                        "worker": str(result.worker_outcome.value),
                        "test": None if result.test_outcome is None else result.test_outcome.value,
                        "timeout": result.output == "timeout",  # cosmic-ray's marker
                        "diff": result.diff or "",
                        "occurrence": m.occurrence,
                    }
                )
            print(json.dumps(out))


def _run(cmd: list[str], **kw: Any) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, check=True, text=True, **kw)


def _tool_python(work: Path) -> str:
    """The interpreter that runs cosmic-ray: this one if it has it, else a venv of its own."""
    try:
        import cosmic_ray  # type: ignore[import-not-found, import-untyped, unused-ignore]  # noqa: F401

        return sys.executable
    except ImportError:
        pass
    venv = work / "tool-venv"
    python = venv / "bin" / "python"
    if not python.exists():
        _run([sys.executable, "-m", "venv", str(venv)])
        _run([str(python), "-m", "pip", "install", "-q", COSMIC_RAY])
    return str(python)


def _prepare(repo: Path, ref: str, work: Path) -> tuple[Path, str, dict[str, str]]:
    """Clone ``ref`` of ``repo`` into ``work/src``; return it, the test interpreter, its env."""
    src = work / "src"
    if src.exists():
        shutil.rmtree(src)
    _run(["git", "clone", "--quiet", str(repo), str(src)])
    _run(["git", "-C", str(src), "checkout", "--quiet", ref])
    pkg = src / "_pkg" / "motiond"
    pkg.mkdir(parents=True)
    for layer in LAYERS:
        (pkg / layer).symlink_to(Path("..", "..", layer))
    venv = work / "test-venv"
    if not venv.exists():
        _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    python = venv / "bin" / "python"
    site = _run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
    ).stdout.strip()
    # A bare path line: the dependencies' folder joins sys.path, its .pth files (motiond's
    # editable finder among them) are not run.
    Path(site, "_motiond_mutation_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = dict(os.environ, PYTHONPATH=str(src / "_pkg"), PYTHONDONTWRITEBYTECODE="1")
    where = _run(
        [str(python), "-c", "import motiond.daemon.safety as m; print(m.__file__)"],
        capture_output=True,
        env=env,
        cwd=src,
    ).stdout.strip()
    if not where.startswith(str(src)):
        raise SystemExit(f"mutation_run: motiond resolves to {where}, not the clone {src}")
    return src, str(python), env


def fast_set(module: str, src: Path) -> list[str]:
    """The fast test set of ``module`` in the clone ``src``: its :data:`TESTS` files, with every
    other ``test_mutants_*.py`` file of its layer's tests after its own ``test_mutants_*.py``
    files (they are fast, and a behaviour of one module is often pinned by a file written for
    another: a wire mutant by a tick test)."""
    listed = TESTS[module]
    folder = Path(listed[0]).parent
    others = [
        str(p.relative_to(src))
        for p in sorted((src / folder).glob("test_mutants_*.py"))
        if str(p.relative_to(src)) not in listed
    ]
    own = [t for t in listed if Path(t).name.startswith("test_mutants_")]
    rest = [t for t in listed if t not in own]
    return [*own, *others, *rest]


def _session(name: str, module: str, python: str, src: Path, sessions: Path) -> tuple[Path, Path]:
    tests = " ".join(fast_set(module, src))
    command = " ".join(["nice", "-n", "19", *PYTEST, "-x", "-q", "-p", "no:cacheprovider", tests])
    cfg = sessions / f"{name}.toml"
    cfg.write_text(
        "[cosmic-ray]\n"
        f'module-path = "{module}"\n'
        "timeout = 600.0\n"
        "excluded-modules = []\n"
        f'test-command = "{command}"\n'
        "\n[cosmic-ray.distributor]\n"
        'name = "local"\n'
    )
    return cfg, sessions / f"{name}.sqlite"


def _baseline(module: str, python: str, src: Path, env: dict[str, str]) -> float:
    """Seconds the module's tests take on the unmutated code; exits if they fail."""
    start = time.monotonic()
    cmd = ["nice", "-n", "19", *PYTEST, "-x", "-q", "-p", "no:cacheprovider"]
    done = subprocess.run(
        [*cmd, *fast_set(module, src)],
        cwd=src,
        env=env,
        text=True,
        capture_output=True,
        check=False,
    )
    if done.returncode != 0:
        raise SystemExit(
            f"mutation_run: the tests of {module} fail on the unmutated code "
            f"(fix them first):\n{done.stdout[-3000:]}"
        )
    return time.monotonic() - start


def _start_warm(work: Path, python: str, src: Path, env: dict[str, str]) -> list[str]:
    """Start ``warm_pytest.py serve`` for this run (stopped at exit); its ``run`` command.

    The server preloads the third-party modules a collection of every test set imports (never
    motiond, a test module or a conftest: it refuses to), so each mutant's tests start in
    about a second.  A test run that cannot reach it runs pytest cold."""
    warm = Path(__file__).with_name("warm_pytest.py")
    sock = work / "warm.sock"
    preload = work / "warm-preload.txt"
    every = sorted({t for ts in TESTS.values() for t in ts})
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import warm_pytest as w; "
        "from pathlib import Path; "
        "w.preload_list(sys.executable, sys.argv[2], None, sys.argv[4:], Path(sys.argv[3]))"
    )
    _run([python, "-c", code, str(warm.parent), str(src), str(preload), *every], cwd=src, env=env)
    server = subprocess.Popen(
        ["nice", "-n", "19", python, str(warm), "serve", str(sock), str(preload)],
        cwd=src,
        env=env,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    assert server.stdout is not None
    line = server.stdout.readline()  # "serving on ..." once the preload is done
    if "serving on" not in line:
        raise SystemExit(f"mutation_run: the warm pytest server did not start: {line!r}")

    def stop() -> None:
        server.terminate()
        server.wait()

    atexit.register(stop)
    return [python, str(warm), "run", str(sock), "--"]


def _allocate(counts: dict[str, int], total: int, least: int) -> dict[str, int]:
    """Stratified sample sizes: proportional to each module's mutant count, at least ``least``."""
    whole = sum(counts.values())
    return {m: min(n, max(least, round(total * n / whole))) for m, n in counts.items()}


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (centre - half, centre + half)


def _annotation_spans(path: Path) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Where ``path``'s annotations are, if ``from __future__ import annotations`` makes them
    strings that are never evaluated: a mutant there is equivalent by construction."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    future = any(
        isinstance(n, ast.ImportFrom)
        and n.module == "__future__"
        and any(a.name == "annotations" for a in n.names)
        for n in tree.body
    )
    if not future:
        return []
    notes: list[ast.expr] = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            every = [*a.posonlyargs, *a.args, *a.kwonlyargs, a.vararg, a.kwarg]
            notes += [x.annotation for x in every if x is not None and x.annotation is not None]
            if node.returns is not None:
                notes.append(node.returns)
        elif isinstance(node, ast.AnnAssign):
            notes.append(node.annotation)
    return [
        ((n.lineno, n.col_offset), (n.end_lineno or n.lineno, n.end_col_offset or 0)) for n in notes
    ]


def _in_spans(line: int, col: int, spans: list[tuple[tuple[int, int], tuple[int, int]]]) -> bool:
    return any(start <= (line, col) < end for start, end in spans)


def _source_line(src: Path, module: str, line: int) -> str:
    lines = (src / module).read_text(encoding="utf-8").splitlines()
    return lines[line - 1].strip() if 0 < line <= len(lines) else ""


def _equivalent(module: str, r: dict[str, Any]) -> str | None:
    """Why the survivor ``r`` of ``module`` is equivalent, if it was triaged so."""
    lines = r["diff"].splitlines()
    added = [d[1:] for d in lines if d[:1] == "+" and d[:3] != "+++"]
    if not added:  # a deletion (a decorator removed): its removed lines stand for it
        added = [d[1:] for d in lines if d[:1] == "-" and d[:3] != "---"]
    for (m, line, fragment), why in EQUIVALENT.items():
        if m == module and line == r["line"] and any(fragment in a for a in added):
            return why
    return None


def _summarise(
    module: str, entry: dict[str, Any], results: list[dict[str, Any]], src: Path
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Fill ``entry`` with ``module``'s outcomes; its real survivors and its equivalent ones."""
    killed = [r for r in results if r["test"] == "killed"]
    survived = [r for r in results if r["test"] == "survived"]
    incompetent = [r for r in results if r["test"] not in ("killed", "survived")]
    real: list[dict[str, Any]] = []
    equivalent: list[dict[str, Any]] = []
    for r in survived:
        why = _equivalent(module, r)
        row = {
            "where": f"{module}:{r['line']}",
            "operator": r["operator"],
            "operator_full": r["operator"],
            "occurrence": r["occurrence"],
            "code": _source_line(src, module, r["line"]),
            "diff": [d for d in r["diff"].splitlines() if d[:1] in "+-" and d[:3] not in "+++---"],
        }
        if why is None:
            real.append(row)
        else:
            equivalent.append({**row, "why": why})
    entry.update(
        run=len(results),
        killed=len(killed),
        timeouts=sum(r["timeout"] for r in killed),
        survived=len(real),
        equivalent=len(equivalent),
        incompetent=len(incompetent),
    )
    return real, equivalent


_SECOND_LINE_BASELINE: dict[tuple[str, ...], float] = {}  # [s] unmutated run of a test list
_SECOND_LINE_FAILS: dict[tuple[str, ...], str] = {}  # test lists that fail unmutated: why


SECOND_LINE_ONLY_MUTANTS = False  # --second-line mutants: only the test_mutants_*.py files
SECOND_LINE_DESELECT: list[str] = []  # --deselect: tests of features newer than the run's code
# How a test run starts pytest: ``python -m pytest`` (``--cold``), or through the warm server of
# ``warm_pytest.py`` (the default), which forks a process with pytest's and the tests' third-party
# imports done (never motiond's): ~1.3 s a killed mutant instead of ~7 s.
PYTEST: list[str] = []  # [python, ...] up to the pytest arguments; set by main()


def _second_line_files(module: str, src: Path) -> list[str]:
    """:data:`SECOND_LINE`'s test files for ``module`` in ``src``, in order, each once (only
    its ``test_mutants_*.py`` files with ``--second-line mutants``)."""
    files: list[str] = []
    patterns = SECOND_LINE[module]
    if SECOND_LINE_ONLY_MUTANTS:
        patterns = [p for p in patterns if Path(p).name == "test_mutants_*.py"]
    for pattern in patterns:
        for p in sorted(src.glob(pattern)):
            for f in sorted(p.glob("test_*.py")) if p.is_dir() else [p]:
                name = str(f.relative_to(src))
                if name not in files:
                    files.append(name)
    return files


def _recheck(
    module: str,
    survivors: list[dict[str, Any]],
    cosmic: list[str],
    python: str,
    src: Path,
    env: dict[str, str],
) -> str | None:
    """Run each survivor of ``module`` again against :data:`SECOND_LINE`; mark it with
    ``second_line``: ``killed`` or ``survived`` (the source is restored after each).  Returns
    why nothing was rechecked — the second line fails on the unmutated code (with
    ``--tests-ref``, tests newer than the code they test) — or None."""
    tests = _second_line_files(module, src)
    if not tests:
        return "no second line: no test_mutants_*.py file for this layer"
    cmd = ["nice", "-n", "19", *PYTEST, "-x", "-q", "-p", "no:cacheprovider", *tests]
    cmd += [f"--deselect={d}" for d in SECOND_LINE_DESELECT]
    key = tuple(tests)
    if key not in _SECOND_LINE_BASELINE:  # one baseline per test list, not per module
        start = time.monotonic()
        base = subprocess.run(cmd, cwd=src, env=env, capture_output=True, check=False)
        if base.returncode != 0:
            tail = base.stdout.decode(errors="replace").strip().splitlines()[-1:]
            _SECOND_LINE_BASELINE[key] = -1.0
            _SECOND_LINE_FAILS[key] = f"the second line fails unmutated: {' '.join(tail)}"
        else:
            _SECOND_LINE_BASELINE[key] = time.monotonic() - start
    if key in _SECOND_LINE_FAILS:
        return _SECOND_LINE_FAILS[key]
    timeout = 3 * _SECOND_LINE_BASELINE[key] + 10
    for r in survivors:
        _run([*cosmic, "apply", module, r["operator_full"], str(r["occurrence"])], cwd=src)
        try:
            done = subprocess.run(
                cmd, cwd=src, env=env, capture_output=True, timeout=timeout, check=False
            )
            r["second_line"] = "survived" if done.returncode == 0 else "killed"
        except subprocess.TimeoutExpired:
            r["second_line"] = "killed"  # a hang is noticed
        finally:
            _run(["git", "-C", str(src), "checkout", "--quiet", "--", module])
    return None


def _rates(report: dict[str, Any], counts: dict[str, int]) -> dict[str, Any]:
    """The pooled kill rate (Wilson 95 % interval) and the stratified estimate (each module
    weighted by its mutant count; normal 95 % interval with the finite-population correction)
    over the modules that ran."""
    ran = {m: e for m, e in report["modules"].items() if e.get("killed", 0) + e.get("survived", 0)}
    k = sum(e["killed"] for e in ran.values())
    n = sum(e["killed"] + e["survived"] for e in ran.values())
    low, high = _wilson(k, n)
    whole = sum(counts[m] for m in ran)
    strat = var = 0.0
    for m, e in ran.items():
        nm = e["killed"] + e["survived"]
        p = e["killed"] / nm
        w = counts[m] / whole
        strat += w * p
        var += w * w * p * (1 - p) / nm * (counts[m] - nm) / max(counts[m] - 1, 1)
    half = 1.96 * math.sqrt(var)
    second = [e for e in ran.values() if "second_line_killed" in e]
    after = {}
    if second:
        k2 = k + sum(e["second_line_killed"] for e in second)
        low2, high2 = _wilson(k2, n)
        after = {
            "killed_after_second_line": k2,
            "kill_rate_after_second_line": round(k2 / n, 4),
            "kill_rate_after_second_line_95ci_wilson": [round(low2, 4), round(high2, 4)],
            "rechecked_modules": [m for m, e in ran.items() if "second_line_killed" in e],
        }
    return {
        **after,
        "killed": k,
        "scored": n,
        "kill_rate": round(k / n, 4) if n else None,
        "kill_rate_95ci_wilson": [round(low, 4), round(high, 4)],
        "kill_rate_stratified": round(strat, 4),
        "kill_rate_stratified_95ci": [round(strat - half, 4), round(min(strat + half, 1.0), 4)],
        "modules_not_run": [m for m in report["modules"] if m not in ran],
    }


def _items(tool: str, me: str, db: Path, src: Path, module: str) -> tuple[list[Any], list[str]]:
    """``module``'s mutants in session ``db`` but those of annotations; and those."""
    every = json.loads(_run([tool, me, _HELPER, "items", str(db)], capture_output=True).stdout)
    spans = _annotation_spans(src / module)
    notes = [i["job"] for i in every if _in_spans(i["line"], i["col"], spans)]
    gone = set(notes)
    return [i for i in every if i["job"] not in gone], notes


def _unskip(db: Path, jobs: list[str]) -> None:
    """Make ``jobs`` of session ``db`` pending again (their "not sampled" result removed)."""
    import sqlite3

    with sqlite3.connect(db) as con:
        con.executemany("DELETE FROM work_results WHERE job_id = ?", [(j,) for j in jobs])


def _pending(db: Path) -> list[str]:
    """The jobs of session ``db`` that have no result (started and stopped by a time box)."""
    import sqlite3

    with sqlite3.connect(db) as con:
        rows = con.execute(
            "SELECT job_id FROM work_items WHERE job_id NOT IN (SELECT job_id FROM work_results)"
        ).fetchall()
    return [r[0] for r in rows]


def _run_rounds(
    args: argparse.Namespace,
    items: dict[str, list[dict[str, Any]]],
    notes: dict[str, list[str]],
    sizes: dict[str, int],
    paths: dict[str, tuple[Path, Path]],
    report: dict[str, Any],
    rng: random.Random,
    deadline: dt.datetime | None,
    cosmic: list[str],
    tool: str,
    me: str,
    python: str,
    src: Path,
    env: dict[str, str],
) -> None:
    """Run the sampled mutants in ``args.rounds`` rounds over the modules: each round runs the
    next share of every module's sample (in the seeded sample's order), so a time box cuts
    every module's sample short by about the same share, not the last modules whole."""
    chosen: dict[str, list[str]] = {}
    sessions = paths[next(iter(paths))][1].parent
    for module in items:
        cfg, db = paths[module]
        report["modules"][module] = {
            "mutants": len(items[module]),
            "annotation_mutants": len(notes[module]),
            "sampled": sizes[module],
        }
        chosen[module] = rng.sample([i["job"] for i in items[module]], sizes[module])
        skip_file = sessions / "skip.json"  # everything first: each round un-skips its share
        skip_file.write_text(json.dumps([i["job"] for i in items[module]] + notes[module]))
        _run([tool, me, _HELPER, "skip", str(db), str(skip_file)])
    baselines: dict[tuple[str, ...], float] = {}  # [s] each test set's unmutated run
    rounds = max(1, args.rounds)
    boxed = False
    for r in range(rounds):
        for module in items:
            share = math.ceil(sizes[module] / rounds)
            jobs = chosen[module][r * share : (r + 1) * share]
            if not jobs or boxed:
                continue
            entry = report["modules"][module]
            cfg, db = paths[module]
            left = None if deadline is None else (deadline - dt.datetime.now(dt.timezone.utc))
            if left is not None and left.total_seconds() <= 0:
                boxed = True
                break
            key = tuple(fast_set(module, src))
            if key not in baselines:  # modules that share a test set share its baseline
                try:
                    baselines[key] = _baseline(module, python, src, env)
                except SystemExit as failed:  # this module is not run; the others are
                    baselines[key] = -1.0
                    entry["not_run"] = str(failed)[-600:]
            base = baselines[key]
            if base < 0:
                entry.setdefault("not_run", "its tests fail on the unmutated code")
                continue
            entry["baseline_s"] = round(base, 1)
            text = re.sub(r"(?m)^timeout = .*$", f"timeout = {3 * base + 10:.1f}", cfg.read_text())
            cfg.write_text(text)
            _unskip(db, jobs)
            execute = subprocess.Popen(
                ["nice", "-n", "19", *cosmic, "exec", str(cfg), str(db)],
                cwd=src,
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,  # its tests too: a time box ends the whole group
            )
            try:
                execute.wait(None if left is None else max(1.0, left.total_seconds() - base))
            except subprocess.TimeoutExpired:
                os.killpg(execute.pid, signal.SIGKILL)
                execute.wait()
                entry["time_boxed"] = True
                boxed = True
            _run(["git", "-C", str(src), "checkout", "--quiet", "--", module])  # a killed exec
            stopped = _pending(db)  # un-skipped but not run before the time box: not sampled
            if stopped:
                skip_file = sessions / "skip.json"
                skip_file.write_text(json.dumps(stopped))
                _run([tool, me, _HELPER, "skip", str(db), str(skip_file)])
        if boxed:
            break
    report["rounds"] = rounds


def merge_reports(reports: list[dict[str, Any]]) -> dict[str, Any]:
    """One report of runs over disjoint modules: their modules, survivors and rates together."""
    modules: dict[str, Any] = {}

    def ran(e: dict[str, Any]) -> bool:
        return bool(e.get("killed", 0) + e.get("survived", 0))

    commits = {r["commit"] for r in reports}
    for r in reports:
        for m, e in r["modules"].items():
            if m in modules and ran(modules[m]) and ran(e):
                if len(commits) > 1:
                    raise SystemExit(f"mutation_run --merge: {m} ran on two commits")
                # Two seeded samples of one module on one commit: their union is a sample too
                # (a mutant drawn by both counts twice — rare, and as likely killed as any).
                both = dict(modules[m])
                for k in ("run", "killed", "survived", "equivalent", "timeouts", "incompetent"):
                    both[k] = both.get(k, 0) + e.get(k, 0)
                both["sampled"] = both.get("sampled", 0) + e.get("sampled", 0)
                both["merged_runs"] = both.get("merged_runs", 1) + 1
                modules[m] = both
            elif m not in modules or ran(e):  # a module the time box left out yields to a run
                modules[m] = e
    merged: dict[str, Any] = {
        "tool": COSMIC_RAY,
        "commits": sorted({r["commit"] for r in reports}),
        "seeds": sorted({r["seed"] for r in reports if r["seed"] is not None}),
        "modules": modules,
        "sample": sum(e["sampled"] for e in modules.values()),
        "scored_run": sum(e.get("run", 0) for e in modules.values()),
        "minutes": max(r["minutes"] for r in reports),
    }
    merged.update(_rates(merged, {m: e["mutants"] for m, e in modules.items()}))
    merged["survivors"] = [s for r in reports for s in r["survivors"]]
    merged["equivalent"] = [s for r in reports for s in r["equivalent"]]
    return merged


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == _HELPER:
        _db_helper(sys.argv[2:])
        return
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repo", type=Path, default=Path(__file__).resolve().parents[2])
    parser.add_argument("--ref", default="HEAD", help="commit to mutate (default: HEAD)")
    parser.add_argument("--work", type=Path, default=Path("/tmp/motiond-mutation"))
    parser.add_argument("--modules", nargs="*", default=list(TESTS), help="files to mutate")
    parser.add_argument("--sample", type=int, default=0, help="mutants to run (0: all of them)")
    parser.add_argument("--min-per-module", type=int, default=8)
    parser.add_argument("--seed", type=int, default=20)
    parser.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="run the sample in this many rounds over the modules (a time box then cuts "
        "every module short, not the last ones whole)",
    )
    parser.add_argument("--until", help="UTC HH:MM: start no mutant after it (time box)")
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="run nothing: report the sessions of the last run in --work again (after triage)",
    )
    parser.add_argument(
        "--recheck",
        action="store_true",
        help="run each survivor again against the wider tests of its layer (SECOND_LINE)",
    )
    parser.add_argument(
        "--tests-ref",
        help="with --recheck: the commit whose tests/ the second line runs (default: the run's)",
    )
    parser.add_argument(
        "--second-line",
        choices=("wide", "mutants"),
        default="wide",
        help="with --recheck: the layer's wider tests (SECOND_LINE), or only its "
        "test_mutants_*.py files (minutes instead of hours when many survive: a survivor of "
        "those may still be killed by the wider tests, and is counted a survivor)",
    )
    parser.add_argument(
        "--cold",
        action="store_true",
        help="start every test run as a fresh `python -m pytest` (no warm server: ~7 s a "
        "mutant instead of ~1.3 s; the same outcomes)",
    )
    parser.add_argument(
        "--deselect",
        action="append",
        default=[],
        metavar="NODEID",
        help="with --recheck: leave this test out of the second line (pytest --deselect; for "
        "--tests-ref tests of a feature the run's older code does not have; say so with the "
        "figure)",
    )
    parser.add_argument(
        "--merge",
        nargs="+",
        type=Path,
        metavar="REPORT",
        help="run nothing: print the rates of these reports (JSON of runs over disjoint "
        "modules, e.g. two runs side by side on a 2-core host) taken together",
    )
    args = parser.parse_args()
    if args.merge:
        print(json.dumps(merge_reports([json.loads(p.read_text()) for p in args.merge]), indent=2))
        return
    global SECOND_LINE_ONLY_MUTANTS
    SECOND_LINE_ONLY_MUTANTS = args.second_line == "mutants"
    SECOND_LINE_DESELECT[:] = args.deselect
    unknown = [m for m in args.modules if m not in TESTS]
    if unknown:
        raise SystemExit(f"mutation_run: no tests mapped for {unknown}; known: {list(TESTS)}")
    deadline = None
    if args.until:
        hh, mm = (int(x) for x in args.until.split(":"))
        now = dt.datetime.now(dt.timezone.utc)
        deadline = now.replace(hour=hh, minute=mm, second=0, microsecond=0)
        if deadline < now:
            deadline += dt.timedelta(days=1)

    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    tool = _tool_python(work)
    me = str(Path(__file__).resolve())
    sessions = work / "sessions"
    if args.report_only:
        src = work / "src"
        if not sessions.exists():
            raise SystemExit(f"mutation_run: no sessions in {sessions}: run without --report-only")
        python = str(work / "test-venv" / "bin" / "python")
        env = dict(os.environ, PYTHONPATH=str(src / "_pkg"), PYTHONDONTWRITEBYTECODE="1")
    else:
        src, python, env = _prepare(args.repo, args.ref, work)
        if sessions.exists():
            shutil.rmtree(sessions)
        sessions.mkdir()
    commit = _run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True).stdout.strip()
    PYTEST[:] = [python, "-m", "pytest"]
    if not args.cold:
        PYTEST[:] = _start_warm(work, python, src, env)
    cosmic = [tool, "-m", "cosmic_ray.cli"]
    if args.recheck and args.tests_ref:
        _run(["git", "-C", str(src), "fetch", "--quiet", str(args.repo), args.tests_ref])
        _run(["git", "-C", str(src), "checkout", "--quiet", "FETCH_HEAD", "--", "tests"])

    items: dict[str, list[dict[str, Any]]] = {}
    paths: dict[str, tuple[Path, Path]] = {}
    notes: dict[str, list[str]] = {}  # mutants of annotations (never evaluated)
    for module in args.modules:
        name = module.replace("/", "_").removesuffix(".py")
        cfg, db = sessions / f"{name}.toml", sessions / f"{name}.sqlite"
        if not args.report_only:
            cfg, db = _session(name, module, python, src, sessions)
            _run([*cosmic, "init", str(cfg), str(db)], cwd=src, capture_output=True)
        elif not db.exists():
            continue
        items[module], notes[module] = _items(tool, me, db, src, module)
        paths[module] = (cfg, db)
    counts = {m: len(v) for m, v in items.items()}
    if args.report_only:
        sizes = {m: sum(not i["skipped"] for i in v) for m, v in items.items()}
    elif args.sample:
        sizes = _allocate(counts, args.sample, args.min_per_module)
    else:
        sizes = dict(counts)

    rng = random.Random(args.seed)
    report: dict[str, Any] = {
        "tool": COSMIC_RAY,
        "commit": commit,
        "seed": None if args.report_only else args.seed,  # a report does not know the run's
        "sample": sum(sizes.values()),
        "modules": {},
    }
    survivors: list[dict[str, Any]] = []
    equivalents: list[dict[str, Any]] = []
    started = time.monotonic()
    if not args.report_only:
        _run_rounds(
            args,
            items,
            notes,
            sizes,
            paths,
            report,
            rng,
            deadline,
            cosmic,
            tool,
            me,
            python,
            src,
            env,
        )
    for module in items:
        cfg, db = paths[module]
        entry = report["modules"].setdefault(
            module,
            {
                "mutants": counts[module],
                "annotation_mutants": len(notes[module]),
                "sampled": sizes[module],
            },
        )
        results = json.loads(
            _run([tool, me, _HELPER, "results", str(db)], capture_output=True).stdout
        )
        if args.report_only and not any(i["skipped"] for i in items[module]):
            entry.update(sampled=0, not_run="not started")  # the run was stopped before it
            continue
        if not results:
            entry.setdefault("not_run", "time box reached before this module")
            continue
        real, equivalent = _summarise(module, entry, results, src)
        if args.recheck and real:
            failed = _recheck(module, real, cosmic, python, src, env)
            if failed is None:
                entry["second_line_killed"] = sum(r["second_line"] == "killed" for r in real)
                real = [r for r in real if r["second_line"] == "survived"]
            else:
                entry["second_line_not_run"] = failed
        survivors += real
        equivalents += equivalent

    report["sample"] = sum(e["sampled"] for e in report["modules"].values())
    report["scored_run"] = sum(e.get("run", 0) for e in report["modules"].values())
    report.update(_rates(report, counts))
    report.update(
        minutes=round((time.monotonic() - started) / 60, 1),
        survivors=survivors,
        equivalent=equivalents,
    )
    print(json.dumps(report, indent=2, ensure_ascii=False))


if __name__ == "__main__":
    main()
