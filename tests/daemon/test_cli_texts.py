"""What a user reads: plain ``--help`` texts, and only commands that exist.

- Every ``--help`` of ``motiond`` and ``motionctl``, every sub-command's included, is plain
  text: no reST markup (````literal````, ``:class:`…```, ``::`` blocks, directives).
- Every command the code base or its docs suggest — ``motiond …`` / ``motionctl …`` in
  backticks in the sources and docs, and the lines of the docs' code blocks — parses with the
  real parsers (placeholders such as ``<rig>.yaml``, ``[--rate 5]``, ``on|off``, ``--port …`` and
  ``estop | reset`` read the way a reader would).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import shlex
from collections.abc import Iterator
from pathlib import Path

import pytest

from motiond.daemon import cli, motionctl

ROOT = Path(__file__).resolve().parents[2]
SOURCES = ("controllers", "daemon", "drivers", "sim_backend", "configs")
RST = re.compile(
    r"``|:(?:class|func|meth|mod|attr|data|exc|obj|ref|doc):`|::\s*$|^\s*\.\. \w", re.M
)


def _parsers() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """Every parser and sub-parser of both programs, by its command line."""
    todo = [("motiond", cli.build_parser()), ("motionctl", motionctl.build_parser())]
    while todo:
        name, parser = todo.pop()
        yield name, parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for word, sub in action.choices.items():
                    todo.append((f"{name} {word}", sub))


PARSERS = dict(_parsers())


def test_every_sub_command_is_covered() -> None:
    assert {"motiond sim", "motiond torque-off", "motiond check-config", "motiond run"} <= set(
        PARSERS
    )
    assert {"motionctl hold", "motionctl stop", "motionctl shutdown", "motionctl watch"} <= set(
        PARSERS
    )


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_help_is_plain_text(name: str) -> None:
    parser = PARSERS[name]
    texts = [parser.description or "", parser.epilog or "", parser.format_help()]
    texts += [a.help for a in parser._actions if isinstance(a.help, str)]
    for text in texts:
        found = RST.search(text)
        assert found is None, f"{name} --help shows reST markup {found.group()!r} in:\n{text}"


# --- suggested commands -------------------------------------------------------------------------

INLINE = re.compile(r"`((?:motiond|motionctl)(?: [^`\n]*)?)`")
FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.M | re.S)
MESSAGE = re.compile(r"\S+( \S+)?: ")  # `motionctl goto: invalid_request …` quotes output


def _suggestions() -> list[tuple[str, str]]:
    """(file:line, command) for every command the sources and docs suggest."""
    files = [p for d in SOURCES for p in sorted((ROOT / d).rglob("*.py"))]
    files += [p for d in SOURCES for p in sorted((ROOT / d).rglob("*.yaml"))]
    files += [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]
    found: list[tuple[str, str]] = []
    for path in files:
        text = path.read_text(encoding="utf-8")
        rel = path.relative_to(ROOT)

        def where(offset: int, text: str = text, rel: Path = rel) -> str:
            return f"{rel}:{text.count(chr(10), 0, offset) + 1}"

        for m in INLINE.finditer(text):
            if not MESSAGE.match(m.group(1)):
                found.append((where(m.start()), m.group(1)))
        if path.suffix == ".md":
            for block in FENCE.finditer(text):
                offset = block.start(1)
                for line in block.group(1).splitlines(keepends=True):
                    command = line.strip().removeprefix("$ ")
                    if re.match(r"(motiond|motionctl)( |$)", command) and not MESSAGE.match(
                        command
                    ):
                        found.append((where(offset), command))
                    offset += len(line)
    return found


def _as_typed(command: str) -> list[str]:
    """The command as a reader would type it: comments dropped, ``[optional]`` parts left
    out, ``a|b`` → ``a``, ``<placeholder>`` and upper-case metavars given a value."""
    command = command.split(" #")[0].strip()
    command = re.split(r" [|/>] ", command)[0]  # `motionctl estop | reset`: the first one
    while re.search(r"\[[^\[\]]*\]", command):  # `[--wait [DURATION]]`: inside out
        command = re.sub(r"\[[^\[\]]*\]", "", command)
    command = re.sub(r"(\S+?)\|\S+", r"\1", command)
    command = re.sub(r"<[^<>]*>", "x", command)
    command = re.sub(r"(?<= )(…|\.\.\.)(?= |$)", "x", command)  # `--port …`: some value
    return shlex.split(command)


SUGGESTED = _suggestions()


def test_the_suggestions_were_found() -> None:
    commands = {c for _, c in SUGGESTED}
    assert any(c.startswith("motionctl stop") for c in commands)
    assert any(c.startswith("motiond torque-off") for c in commands)
    assert len(SUGGESTED) > 30


def _parse(argv: list[str]) -> tuple[int, str]:
    """(exit code, standard error) of parsing ``argv`` with its program's real parser; 0 when
    it parses."""
    program, *rest = argv
    parser = cli.build_parser() if program == "motiond" else motionctl.build_parser()
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            parser.parse_args(rest)
    except SystemExit as exc:
        return int(exc.code or 0), err.getvalue().strip()
    return 0, ""


@pytest.mark.parametrize(("where", "command"), SUGGESTED, ids=[w for w, _ in SUGGESTED])
def test_every_suggested_command_exists(where: str, command: str) -> None:
    argv = _as_typed(command)
    code, err = _parse(argv)
    if code and "the following arguments are required" in err:
        # A mention of the command by name (`motiond sim`, `motionctl goto`): it must exist.
        code, err = _parse([*argv, "--help"])
    assert code == 0, f"{where}: `{command}` does not parse: {err}"


def test_a_command_that_does_not_exist_is_caught() -> None:
    """The check above can fail: the bring-up hint this issue found, as it was."""
    assert _parse(_as_typed("motiond torque off"))[0] == 2
    assert _parse(_as_typed("motiond torque off --help"))[0] == 2
    assert _parse(_as_typed("motionctl shutdown now"))[0] == 2
