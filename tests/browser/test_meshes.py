"""The 3-D view draws a rig's own meshes: the arm from a URDF file whose links are STL meshes
(tests/daemon/test_dashboard_meshes.py's rig), on the real ``motiond --sim --dashboard``. Oracles:
the browser's own record of the meshes it fetched (status 200, from the daemon) and the pixels of
the view."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from playwright.sync_api import Response

from tests.browser.conftest import PAGE_TIMEOUT, POLL_MS, Tab
from tests.browser.support import dashboard_daemon, pixels
from tests.browser.test_dashboard import canvas
from tests.daemon.test_dashboard_meshes import write_mesh_rig

pytestmark = [pytest.mark.browser, pytest.mark.flaky(reruns=1)]


def test_the_3d_view_draws_the_urdfs_meshes(tab: Tab, tmp_path: Path) -> None:
    rig = write_mesh_rig(tmp_path)
    data = yaml.safe_load(rig.read_text(encoding="utf-8"))
    data["api"] = {"socket": str(tmp_path / "api.sock")}
    rig.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    meshes: dict[str, int] = {}

    def on_response(response: Response) -> None:
        if "/v1/urdf/meshes/" in response.url:
            meshes[response.url.split("/v1/urdf/meshes/", 1)[1]] = response.status

    tab.context.on("response", on_response)
    with dashboard_daemon(tmp_path, config=rig) as dashboard:
        tab.open(dashboard)
        tab.page.wait_for_function(
            "() => performance.getEntriesByType('resource')"
            ".filter(e => e.name.includes('/v1/urdf/meshes/')).length >= 2",
            timeout=PAGE_TIMEOUT,
            polling=POLL_MS,
        )
        assert meshes == {"0/base.stl": 200, "1/arm.stl": 200}, meshes
        assert all(u.startswith(dashboard.origin) for u in tab.requests if "meshes" in u)
        rgb = pixels(canvas(tab.page))
        background = np.median(rgb.reshape(-1, 3), axis=0)
        drawn = float((np.abs(rgb - background).max(axis=2) > 24).mean())
        assert 0.002 < drawn < 0.95, drawn
