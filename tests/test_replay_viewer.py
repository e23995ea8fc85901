"""A replay in Rerun's web viewer, served locally and screenshotted by headless Chromium
(scripts/replay_screenshot.py): the 3-D view shows the drones of every subgroup. The disc
detector is checked on drawn images first (a disc counts, a line of the same colour does not)."""

import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest
from _support import require

from swarm_env.replay import GROUP_RGB

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("replay_screenshot", ROOT / "scripts" / "replay_screenshot.py")
assert _spec is not None and _spec.loader is not None
shot = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(shot)


def _canvas():
    return np.full((shot.VIEWPORT[1] * shot.SCALE, shot.VIEWPORT[0] * shot.SCALE, 3), 250, np.uint8)


def test_the_detector_counts_shaded_discs_not_lines():
    require("scipy")
    img = _canvas()
    x0, y0 = (shot.SCALE * v for v in shot.VIEW_BOX[:2])
    yy, xx = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    blue, orange = (np.array(GROUP_RGB[g], float) for g in (0, 1))
    rad = 3.5 * shot.SCALE
    for cx in (x0 + 60, x0 + 120):  # two shaded blue discs, 7 CSS px across (a far drone)
        r = np.hypot(xx - cx, yy - (y0 + 80))
        disc = r <= rad
        img[disc] = np.outer(1.0 - 0.25 * r[disc] / rad, blue).astype(np.uint8)
    w = 2 * shot.SCALE  # a plan's line, 2 CSS px wide
    img[y0 + 200 : y0 + 200 + w, x0 + 20 : x0 + 300] = orange.astype(np.uint8)
    counts = shot.drone_discs(img, 3)
    assert counts == [2, 0, 0]
    assert shot.drone_discs(_canvas(), 3) == [0, 0, 0]
    # outside the 3-D view nothing counts
    img = _canvas()
    img[5:20, 5:20] = blue.astype(np.uint8)
    assert shot.drone_discs(img, 3) == [0, 0, 0]


def test_the_web_viewer_shows_the_drones(tmp_path):
    require("playwright.sync_api")
    require("rerun")
    require("scipy")
    if shot.find_chromium() is None:
        if os.environ.get("SWARM_ENV_REQUIRE_ALL") == "1":
            pytest.fail("Chromium is missing (scripts/test.sh installs Debian's chromium as root)")
        pytest.skip("Chromium is not installed (apt-get install chromium)")
    from swarm_env import replay

    _, rrd = replay.record_expert_episode(tmp_path / "ep.rrd", "random", "pso-mpc", seed=2_000_000)
    out = tmp_path / "shot.png"
    counts = shot.screenshot(rrd, out, n_groups=3, timeout=120.0)
    assert out.exists()
    assert min(counts) >= 1, f"drone discs per subgroup: {counts}"
    # the viewer's server (a launcher and its binary) is gone
    left = []
    for proc in Path("/proc").iterdir():
        try:
            cmd = (proc / "cmdline").read_bytes()
        except OSError:
            continue
        if str(rrd).encode() in cmd and (proc / "stat").read_text().split()[2] != "Z":
            left.append(cmd.replace(b"\0", b" ").decode())
    assert not left, f"the rerun server outlived the screenshot: {left}"
