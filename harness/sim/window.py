"""A live window for ``render_mode="human"``: the top view (:mod:`harness.sim.render`), shown
with pygame at the task's ``render_fps``.

Headless-safe: with no display (on Linux, neither ``$DISPLAY`` nor ``$WAYLAND_DISPLAY``,
and no ``$SDL_VIDEODRIVER`` naming a driver), or without pygame, no window is opened;
one warning (logged) says why and the episode goes on, ``render()`` returning None as
PettingZoo's human mode does. ``SDL_VIDEODRIVER=dummy`` is a display that draws
nowhere: what the tests (and PettingZoo's ``render_test``) use. Closing the window
stops the drawing, not the episode. Nothing here knows about tasks or worlds.
"""

from __future__ import annotations

import logging
import os
import sys
import time

import numpy as np


def display_available() -> str | None:
    """None when a window can be opened, else why not (one sentence)."""
    if os.environ.get("SDL_VIDEODRIVER"):
        return None  # pygame is told which video driver to use (dummy draws nowhere)
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        return "there is no display ($DISPLAY and $WAYLAND_DISPLAY are unset)"
    return None


class TopViewWindow:
    """One window showing frames (H x W x 3 uint8 arrays) as they come, ``fps`` at most."""

    def __init__(self, title: str, fps: float = 10.0):
        self.title, self.fps = title, float(fps)
        self._screen = None
        self._pygame = None
        self._off = False
        self._last = 0.0

    def _open(self, size: tuple[int, int]) -> bool:
        why = display_available()
        if why is None:
            try:
                import pygame
            except ImportError as exc:  # pragma: no cover - pygame ships with mpe2 here
                why = f"pygame is not installed ({exc}); pip install pygame-ce"
        if why is None:
            try:
                pygame.display.init()
                self._screen = pygame.display.set_mode(size)
                pygame.display.set_caption(self.title)
                self._pygame = pygame
            except Exception as exc:  # a display that refuses the window
                why = f"the window could not be opened ({type(exc).__name__}: {exc})"
        if why is not None:
            logging.getLogger(__name__).warning(
                f"render_mode='human': {why}; no window is shown (render_mode='rgb_array' "
                "gives the frames)")
            self._off = True
            return False
        return True

    def show(self, frame: np.ndarray) -> None:
        """Draw ``frame``; waits so that frames come at most ``fps`` a second."""
        if self._off:
            return
        h, w = frame.shape[:2]
        if self._screen is None and not self._open((w, h)):
            return
        pygame = self._pygame
        for event in pygame.event.get():
            if event.type == pygame.QUIT:  # closed by the user: stop drawing, go on
                self.close()
                self._off = True
                return
        if self._screen.get_size() != (w, h):
            self._screen = pygame.display.set_mode((w, h))
        # pygame's surfaces are (x, y): the transpose of an image's rows and columns.
        pygame.surfarray.blit_array(self._screen, np.ascontiguousarray(frame.swapaxes(0, 1)))
        pygame.display.flip()
        # A driver that draws nowhere (dummy, offscreen) has no one to wait for.
        shown = os.environ.get("SDL_VIDEODRIVER", "") not in ("dummy", "offscreen")
        wait = 1.0 / self.fps - (time.monotonic() - self._last) if self.fps > 0 else 0.0
        if shown and wait > 0:
            time.sleep(wait)
        self._last = time.monotonic()

    @property
    def is_open(self) -> bool:
        return self._screen is not None

    def close(self) -> None:
        if self._screen is not None:
            self._pygame.display.quit()
            self._screen = None
