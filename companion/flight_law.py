"""The bookkeeping every descent law of a policy file keeps (``companion.guidance.CalmDescent``,
``companion.docking.WaveDock``): which vehicles it flew at the last step, for how many
steps since their reset, and which it has handed to the network for good. The companion
reads these for its flight log and summary and hands vehicles over on a hold."""

from __future__ import annotations

import numpy as np


class HandoverBook:
    """Mixin: call :meth:`_open_book` from ``__post_init__`` and :meth:`_reset_book` from ``reset``."""

    def _open_book(self, n: int) -> None:
        self._handed_over = np.zeros(n, dtype=bool)
        self._flown = np.zeros(n, dtype=int)
        self._flew = np.zeros(n, dtype=bool)

    def _reset_book(self, index: np.ndarray | slice) -> None:
        self._handed_over[index] = False
        self._flown[index] = 0
        self._flew[index] = False

    @property
    def handed_over(self) -> np.ndarray:
        """Which vehicles the network flies for the rest of the descent."""
        return self._handed_over.copy()

    @property
    def flown_steps(self) -> np.ndarray:
        """How many steps this law flew each vehicle since its reset."""
        return self._flown.copy()

    @property
    def flew(self) -> np.ndarray:
        """Which vehicles this law flew at the last step."""
        return self._flew.copy()

    def hand_over(self, index: np.ndarray | slice) -> None:
        """Give the vehicles ``index`` to the network for the rest of the descent."""
        self._handed_over[index] = True
        self._flew[index] = False
