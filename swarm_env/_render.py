"""Rendering shared by the ParallelEnv and the Gymnasium env: ``rgb_array`` frames from the
Rust renderer, and a window for ``render_mode="human"``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.image import AxesImage

    from swarm_env._core import CoreEnv

RENDER_MODES = ["rgb_array", "human"]


def check_render_size(render_size: Any) -> tuple[int, int]:
    """``(width, height)`` as ints within 16..8192 pixels, else ``ValueError``."""
    try:
        w, h = (int(v) for v in render_size)
    except (TypeError, ValueError, OverflowError) as e:
        raise ValueError(f"render_size must be (width, height), got {render_size!r}") from e
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise ValueError(f"render_size must be within 16..8192 pixels, got {render_size!r}")
    return w, h


class RenderMixin:
    """``render()``/``close()`` over ``self._core`` (a ``CoreEnv``)."""

    render_mode: str | None
    _core: CoreEnv
    _render_size: tuple[int, int]
    _viewer: HumanViewer | None = None

    def _init_render(self, render_mode: str | None, render_size: tuple[int, int]) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self._render_size = check_render_size(render_size)
        self._viewer = None

    def render(self) -> npt.NDArray[np.uint8] | None:
        """``rgb_array``: an (H, W, 3) uint8 frame (top view left, side view right);
        ``human``: shows it in a window and returns None."""
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        frame = self._core.render(*self._render_size)
        if self.render_mode == "rgb_array":
            return frame
        if self._viewer is None:
            self._viewer = HumanViewer(float(getattr(self, "metadata", {}).get("render_fps", 10)))
        self._viewer.show(frame)
        return None

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


class HumanViewer:
    """A matplotlib window that displays frames; silent on non-interactive backends (Agg),
    so ``render_mode="human"`` never fails on a headless machine."""

    def __init__(self, fps: float) -> None:
        self._fps = fps
        self._fig: Figure | None = None
        self._img: AxesImage | None = None

    def show(self, frame: npt.NDArray[np.uint8]) -> None:
        import matplotlib
        import matplotlib.pyplot as plt

        if self._fig is None or self._img is None:
            self._fig, ax = plt.subplots(figsize=(frame.shape[1] / 100, frame.shape[0] / 100), dpi=100)
            ax.set_axis_off()
            self._fig.subplots_adjust(0, 0, 1, 1)
            self._img = ax.imshow(frame)
        else:
            self._img.set_data(frame)
        backend = matplotlib.get_backend().lower()
        if backend not in ("agg", "pdf", "ps", "svg", "cairo", "template") and "inline" not in backend:
            plt.pause(1.0 / self._fps)

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
            self._img = None
