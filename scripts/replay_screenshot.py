"""A screenshot of a replay in Rerun's bundled web viewer, served locally and opened in headless
Chromium (Debian's ``chromium`` package, driven by Playwright).

    python scripts/replay_screenshot.py --out docs/replay_viewer.png               # records one first
    python scripts/replay_screenshot.py --rrd replays/ep.rrd --out shot.png        # or any recording

``rerun --serve-web`` hosts the viewer (HTTP) and the recording (a gRPC relay) on two free
local ports; the page loads the viewer's wasm and renders with Chromium's software
rasteriser (SwiftShader). The script takes a screenshot every second until the 3-D view shows
the drones — discs of every subgroup's colour, wider than the MPC plans' lines of the same
colour (:func:`drone_discs`) — and fails if they have not appeared within ``--timeout`` seconds.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VIEWPORT = (1280, 800)
# Device pixels per CSS pixel of the screenshot.
SCALE = 1
# The 3-D view (swarm_blueprint(view_only=True): every panel collapsed), in CSS pixels: the
# window between the viewer's top bar (and the view's title) and the time controls.
VIEW_BOX = (0, 70, VIEWPORT[0], VIEWPORT[1] - 40)
# Chromium as Debian and Ubuntu install it, else what PATH finds.
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")


def find_chromium() -> str | None:
    for name in CHROMIUM_NAMES:
        found = shutil.which(name) or (f"/usr/bin/{name}" if os.access(f"/usr/bin/{name}", os.X_OK) else None)
        if found:
            return found
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def drone_discs(image: np.ndarray, n_groups: int, scale: int = SCALE) -> list[int]:
    """Discs of each subgroup's colour in the 3-D view of a screenshot taken at ``scale``
    device pixels per CSS pixel: pixels of the colour's hue (cosine to it > 0.995, chroma > 60:
    the spheres' shading keeps the hue) that survive an erosion by a square of 3 CSS px
    (the drones do, the MPC plans' thin lines of the same colour do not), counted as connected
    components of at least 3 pixels (a plan crossing a disc can split off a sliver)."""
    from scipy.ndimage import binary_erosion, label

    from swarm_env.replay import GROUP_RGB

    x0, y0, x1, y1 = (scale * v for v in VIEW_BOX)
    view = image[y0:y1, x0:x1, :3].astype(np.float64)
    k = 3 * scale
    chroma = view.max(axis=2) - view.min(axis=2)
    norm = np.linalg.norm(view, axis=2) + 1e-9
    counts = []
    for g in range(n_groups):
        c = np.array(GROUP_RGB[g % len(GROUP_RGB)], np.float64)
        hue = (view @ c) / (norm * np.linalg.norm(c)) > 0.995
        discs = binary_erosion(hue & (chroma > 60), structure=np.ones((k, k), bool))
        labels, n = label(discs)
        sizes = np.bincount(labels.ravel(), minlength=n + 1)[1:]
        counts.append(int((sizes >= 3).sum()))
    return counts


def first_swarm_position(rrd: Path) -> np.ndarray:
    """The mean drone position (m, world frame) of the recording's first frame."""
    from rerun.chunk import RrdReader

    first: tuple[int, np.ndarray] | None = None
    for ch in RrdReader(rrd).stream():
        if ch.entity_path != "/world/drones" or ch.is_static:
            continue
        batch = ch.to_record_batch().to_pydict()
        (col,) = (c for c in batch if c.endswith("Points3D:positions"))
        k = int(np.argmin(batch["step"]))
        if first is None or batch["step"][k] < first[0]:
            first = (int(batch["step"][k]), np.asarray(batch[col][k], np.float64))
    if first is None:
        raise ValueError(f"{rrd} holds no /world/drones frames")
    return first[1].mean(axis=0)


def screenshot(rrd: Path, out: Path, n_groups: int, timeout: float = 90.0, chromium: str | None = None) -> list[int]:
    """Serves ``rrd`` with the 3-D view alone (:func:`swarm_env.replay.swarm_blueprint` with
    ``view_only``), screenshots it into ``out`` once the drones show; returns the discs per
    subgroup (:func:`drone_discs`; ``out`` is written only when every subgroup shows)."""
    from PIL import Image
    from playwright.sync_api import sync_playwright

    from swarm_env import replay

    chromium = chromium or find_chromium()
    if chromium is None:
        raise RuntimeError("no Chromium found: apt-get install chromium (Debian) or put it on PATH")
    rerun = Path(sys.executable).with_name("rerun")
    web, grpc = _free_port(), _free_port()
    url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Frelay"
    deadline = time.monotonic() + timeout
    with tempfile.TemporaryDirectory() as tmp:
        view, shot = Path(tmp) / "view.rbl", Path(tmp) / "shot.png"
        replay.swarm_blueprint(first_swarm_position(rrd), view_only=True).save(replay.APPLICATION_ID, view)
        server = subprocess.Popen(
            [str(rerun), "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc), str(rrd), str(view)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            # `rerun` is a Python launcher that starts the viewer's binary as its child: a process
            # group of their own (setsid) lets the cleanup stop both.
            start_new_session=True,
        )
        try:
            while True:  # the server is up when its HTTP port accepts
                try:
                    socket.create_connection(("127.0.0.1", web), timeout=1).close()
                    break
                except OSError:
                    if time.monotonic() > deadline or server.poll() is not None:
                        raise RuntimeError(f"rerun --serve-web did not start (exit {server.poll()})") from None
                    time.sleep(0.2)
            with sync_playwright() as p:
                browser = p.chromium.launch(
                    executable_path=chromium,
                    args=["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"],
                )
                page = browser.new_page(
                    viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]}, device_scale_factor=SCALE
                )
                page.goto(url)
                counts = [0] * n_groups
                while time.monotonic() < deadline:
                    time.sleep(1.0)
                    page.screenshot(path=str(shot))
                    counts = drone_discs(np.asarray(Image.open(shot).convert("RGB")), n_groups)
                    if min(counts) > 0:
                        time.sleep(1.0)  # let the frame settle
                        page.screenshot(path=str(shot))
                        counts = drone_discs(np.asarray(Image.open(shot).convert("RGB")), n_groups)
                        if min(counts) > 0:
                            out.parent.mkdir(parents=True, exist_ok=True)
                            shutil.copyfile(shot, out)
                        break
                browser.close()
        finally:
            os.killpg(server.pid, signal.SIGTERM)
            try:
                server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(server.pid, signal.SIGKILL)
                server.wait()
    return counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rrd", type=Path, help="a recording (default: record pso-mpc on random, seed 2,000,000)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "replay_viewer.png")
    ap.add_argument("--timeout", type=float, default=90.0, help="seconds to wait for the drones")
    ap.add_argument("--groups", type=int, default=None, help="subgroups to wait for (default: the random preset's)")
    args = ap.parse_args(argv)
    from swarm_env import replay
    from swarm_env.config import make_config

    scenario = make_config("random")
    with tempfile.TemporaryDirectory() as tmp:
        rrd = args.rrd
        if rrd is None:
            _, rrd = replay.record_expert_episode(Path(tmp) / "ep.rrd", "random", "pso-mpc", seed=2_000_000)
        counts = screenshot(rrd, args.out, args.groups or scenario.swarm.n_groups, args.timeout)
    print(f"drone discs per subgroup in the 3-D view: {counts}")
    if min(counts) == 0:
        print(f"the drones did not show within {args.timeout:g} s", file=sys.stderr)
        return 1
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
