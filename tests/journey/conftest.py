"""Fixtures of the user-journey suite: one ``motiond sim`` + ``motiond`` pair per module
(start-up costs seconds of real time; the tests of a module share it and each leaves the rig
healthy, or says what it changed)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.journey.support import RigPair, rig_pair


@pytest.fixture(scope="module")
def luxo(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RigPair]:
    """Luxo on ``motiond sim luxo``'s pty, ready (READY=1 received)."""
    with rig_pair("luxo", tmp_path_factory.mktemp("luxo")) as pair:
        yield pair
