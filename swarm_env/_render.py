"""Showing ``rgb_array`` frames in a window (``render_mode="human"``)."""

from __future__ import annotations

import numpy as np


class HumanViewer:
    """A matplotlib window that displays frames; silent on non-interactive backends (Agg),
    so ``render_mode="human"`` never fails on a headless machine."""

    def __init__(self, fps: float) -> None:
        self._fps = fps
        self._fig = None
        self._img = None

    def show(self, frame: np.ndarray) -> None:
        import matplotlib
        import matplotlib.pyplot as plt

        if self._fig is None:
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
