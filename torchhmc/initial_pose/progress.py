"""Saying what a long start-up step is doing: one logged line, and a live line on a terminal.

The tracker's steps before the first frame (the background learned from the
clip, ``init=auto``'s search, the truth fit) take seconds to minutes; each
logs what it does and, where it counts its work, shows it as a tqdm bar
(:func:`counted`); where it has nothing it can report (an L-BFGS fit), a line
with the seconds elapsed (:func:`busy`). tqdm's own rule decides where a bar
shows: on a terminal, not in a log file or a test's captured output.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from tqdm import tqdm

log = logging.getLogger("torchhmc")


def _label(what: str) -> str:
    """The bar's short label: ``what`` up to its first colon."""
    return what.split(":")[0]


@contextmanager
def busy(what: str, show: bool = True) -> Iterator[None]:
    """Log ``what`` and, on a terminal, keep a line with the seconds elapsed until the
    block ends, then log how long it took (for a step that reports no steps of its own)."""
    log.info("%s", what)
    bar = tqdm(
        desc=_label(what), bar_format="{desc}: {elapsed} elapsed", disable=None if show else True
    )
    done = threading.Event()

    def tick() -> None:
        while not done.wait(1.0):
            bar.refresh()  # tqdm redraws only when told; the fit tells it nothing

    ticker = threading.Thread(target=tick, name="torchhmc-busy", daemon=True)
    ticker.start()
    begun = time.perf_counter()
    try:
        yield
    finally:
        done.set()
        ticker.join()
        bar.close()
    log.info("%s: done in %.1f s", _label(what), time.perf_counter() - begun)


@contextmanager
def counted(
    what: str, total: int, unit: str = "step", show: bool = True
) -> Iterator[Callable[[int], None]]:
    """Log ``what``; the block gets a function that counts ``n`` more of ``total`` done,
    shown as a tqdm bar on a terminal; how long it took is logged at the end."""
    log.info("%s", what)
    begun = time.perf_counter()
    with tqdm(
        total=total, desc=_label(what), unit=unit, leave=False, disable=None if show else True
    ) as bar:
        yield bar.update
    log.info("%s: done in %.1f s", _label(what), time.perf_counter() - begun)
