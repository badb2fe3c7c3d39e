"""Fuzzing the loaders: mutations of every bundled file load or are refused, nothing else.

Every bundled rig config (``configs/*.yaml``, through the daemon's whole loader: YAML,
sections, kinematics, behaviour check, feasibility) and every shipped behaviour example
(``controllers/esm/examples/*.yaml``, loaded and checked in both modes with a small state
budget) is mutated byte-wise and line-wise the way hostile or broken files are: bytes deleted,
inserted (YAML's own punctuation, anchors and aliases, non-UTF-8 bytes, huge numbers, deep
brackets), lines duplicated, dropped or swapped.  The only acceptable outcomes are success and
:class:`ConfigError`; a traceback of any other kind fails the test with the mutant that
caused it.  Deterministic: the suite's hypothesis profile is derandomized
(tests/conftest.py).
"""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motiond.controllers.config_source import ConfigError, decode_config_bytes, load_yaml_text
from motiond.controllers.esm import check, load_network
from motiond.daemon.feasibility import validate_rig
from motiond.daemon.rig_loader import load_rig

CONFIGS = sorted(Path(str(resources.files("motiond.configs"))).glob("*.yaml"))
EXAMPLES = sorted(Path(str(resources.files("motiond.controllers.esm") / "examples")).glob("*.yaml"))

MEMORY_BOUND = 100 * 2**20  # bytes: the bound for a file up to 1 MB

_PIECES = [
    b"&a ", b"*a", b"&b [*a, *a, *a, *a]", b"*b", b"<<: *a", b"!!python/object:os.system ",
    b"[", b"]", b"{", b"}", b": ", b"- ", b"\n", b"\t", b"  ", b"#", b"'", b'"', b"|", b">",
    b"---\n", b"...", b"~", b"%YAML 1.1\n", b"\xff", b"\xc3", b"\xe9", b"\x00", b"\r",
    b"9" * 60, b"1e999", b"-", b".inf", b".nan", b"0x", b"not ", b"(" * 80, b"and ", b" -> ",
    b"int 0.." + b"9" * 45, b"int 0..100000", b"after 1e300s", b"priority 99999999999999",
    b"true", b"null", b"on", b"when", b"?", b"!", b":=", b"motion.play(", b"finished(",
]  # fmt: skip


_VALUES = [
    b"0", b"-1", b"1e999", b"-1e308", b".nan", b".inf", b"99999999999999999999", b"9" * 90,
    b"~", b"[]", b"{}", b"true", b"''", b"x", b"[1, 2]", b"{a: 1}", b"1 rad", b"1e9 deg",
    b"-0.0 s", b"1000000 mm", b"int 0..100000", b"int 5..1", b"[A, A]", b"!!binary aGk=",
    b"2001-12-14", b"'" + b"(" * 60 + b"x" + b")" * 60 + b"'", b"'" + b"not " * 60 + b"x'",
    b"'A -> B when " + b" and ".join([b"x"] * 300) + b"'", b"&v 1", b"*v", b"0x7fffffffffff",
]  # fmt: skip


@st.composite
def mutants(draw: st.DrawFn, original: bytes) -> bytes:
    """``original`` with one to four byte-wise, line-wise or value mutations."""
    data = bytearray(original)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["insert", "delete", "replace", "line", "value", "value"]))
        if kind == "value":  # a key's value replaced: the YAML stays valid, the config not
            lines = bytes(data).split(b"\n")
            keyed = [i for i, line in enumerate(lines) if b": " in line]
            if keyed:
                i = draw(st.sampled_from(keyed))
                key = lines[i].split(b": ", 1)[0]
                lines[i] = key + b": " + draw(st.sampled_from(_VALUES))
                data = bytearray(b"\n".join(lines))
            continue
        at = draw(st.integers(0, len(data)))
        if kind == "insert":
            piece = draw(st.sampled_from(_PIECES))
            data[at:at] = piece * draw(st.sampled_from([1, 1, 1, 3, 100]))
        elif kind == "delete":
            del data[at : at + draw(st.integers(1, 40))]
        elif kind == "replace" and at < len(data):
            data[at] = draw(st.integers(0, 255))
        else:
            lines = bytes(data).split(b"\n")
            i = draw(st.integers(0, len(lines) - 1))
            j = draw(st.integers(0, len(lines) - 1))
            how = draw(st.sampled_from(["duplicate", "drop", "swap", "indent", "dedent"]))
            if how == "duplicate":
                lines.insert(i, lines[i])
            elif how == "drop":
                del lines[i]
            elif how == "swap":
                lines[i], lines[j] = lines[j], lines[i]
            elif how == "indent":
                lines[i] = b"  " + lines[i]
            else:
                lines[i] = lines[i].lstrip()
            data = bytearray(b"\n".join(lines))
    return bytes(data)


def load_rig_bytes(raw: bytes, name: str) -> None:
    load_rig(decode_config_bytes(raw, name), name, check_sections=validate_rig)


def load_behaviour_bytes(raw: bytes, name: str) -> None:
    network = load_network(load_yaml_text(decode_config_bytes(raw, name), name))
    check(network, "both", 3000)


def accepted_or_refused(load: Callable[[bytes, str], None], raw: bytes, name: str) -> None:
    """``load(raw)`` succeeds or raises a ConfigError that names its file; anything else
    propagates and fails the test (hypothesis then prints the smallest such mutant)."""
    refusal: ConfigError | None = None
    try:
        load(raw, name)
    except ConfigError as exc:
        refusal = exc
    if refusal is not None:
        assert refusal.file
        assert str(refusal).startswith(refusal.file)
        assert refusal.problem


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_bundled_config_loads_unmutated(path: Path) -> None:
    load_rig_bytes(path.read_bytes(), path.name)


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_mutated_configs_load_or_are_refused(path: Path) -> None:
    original = path.read_bytes()

    @settings(max_examples=60)
    @given(mutants(original))
    def fuzz(raw: bytes) -> None:
        accepted_or_refused(load_rig_bytes, raw, path.name)

    fuzz()


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_mutated_behaviours_load_or_are_refused(path: Path) -> None:
    original = path.read_bytes()

    @settings(max_examples=60)
    @given(mutants(original))
    def fuzz(raw: bytes) -> None:
        accepted_or_refused(load_behaviour_bytes, raw, path.name)

    fuzz()


@pytest.mark.parametrize("path", [*CONFIGS[:1], *EXAMPLES[:1]], ids=lambda p: p.name)
def test_a_mutant_costs_bounded_memory(path: Path) -> None:
    """The worst pieces repeated a hundred times into a bundled file, measured."""
    load = load_rig_bytes if path in CONFIGS else load_behaviour_bytes
    original = path.read_bytes()
    middle = len(original) // 2
    for piece in (b"&b [*a, *a, *a, *a]", b"[" * 80, b"9" * 60, b"int 0..100000"):
        raw = original[:middle] + piece * 100 + original[middle:]
        tracemalloc.start()
        try:
            accepted_or_refused(load, raw, path.name)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert peak < MEMORY_BOUND, (piece, peak)
