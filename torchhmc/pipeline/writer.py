"""One thread beside the frame loop that does a run's per-frame writing, in order.

Drawing the overlays and encoding four H.264 streams cost about as much as a
filter step at budget 2000 (2026-12-18 profile: 45 ms a frame against 55 ms).
Done in the loop they stall it; done here, the loop hands each frame over and
goes on. The numeric work on both sides (torch, numba, OpenCV, x264) releases
the GIL, so the two overlap on a machine with a core to spare.

The contract the tracker relies on:

- items are handled one at a time, in the order they were put (one thread,
  one FIFO queue): a video gets its frames in order;
- the queue is bounded (``depth`` items), so a writer slower than the loop
  slows the loop down instead of filling the memory with frames;
- an error in the worker is raised again in the caller, as the same
  exception, at the next :meth:`BackgroundWriter.put` or at
  :meth:`BackgroundWriter.close`: the run fails with the writer's error;
- :meth:`BackgroundWriter.close` waits until every item put is handled (an
  interrupted run's videos hold every frame done); :meth:`BackgroundWriter.abort`
  drops what is still queued and waits only for the item in hand.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")

_END = object()  # the sentinel that ends the worker


class BackgroundWriter(Generic[T]):
    """Run ``work(item)`` on one thread for every item :meth:`put`, in order.

    depth: items queued at most before :meth:`put` waits; name: the thread's
    name (seen in a debugger and in py-spy).
    """

    def __init__(self, work: Callable[[T], None], depth: int = 8, name: str = "writer") -> None:
        if depth < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        self._work = work
        self._queue: queue.Queue[object] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._cancelled = threading.Event()
        self._closed = False
        # daemon: a second Ctrl-C that leaves the caller at once must not hang the exit
        self._thread = threading.Thread(target=self._run, name=f"torchhmc-{name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _END:
                return
            if self._error is not None or self._cancelled.is_set():
                continue  # keep taking items so that a waiting put() returns
            try:
                self._work(item)  # type: ignore[arg-type]
            except BaseException as exc:  # handed to the caller's thread, whatever it is
                self._error = exc

    def _raise_pending(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            self._cancelled.set()  # the rest is dropped: the run fails with this error
            raise error

    def put(self, item: T) -> None:
        """Queue ``item`` (waiting while ``depth`` items are queued); raises the worker's
        error, if it had one, instead."""
        if self._closed:
            raise RuntimeError("put() after close() or abort()")
        self._raise_pending()
        while True:
            try:
                self._queue.put(item, timeout=0.5)
                return
            except queue.Full:
                self._raise_pending()  # a worker that failed no longer works the queue down

    def close(self) -> None:
        """Wait until every queued item is handled and the thread has ended; raises the
        worker's error, if it had one."""
        if not self._closed:
            self._closed = True
            self._queue.put(_END)
        self._thread.join()
        self._raise_pending()

    def abort(self) -> None:
        """Drop the queued items, wait for the one in hand, end the thread; a worker's
        error is dropped too (the caller is already failing for its own)."""
        self._cancelled.set()
        if not self._closed:
            self._closed = True
            while True:
                try:
                    self._queue.put(_END, timeout=0.5)
                    break
                except queue.Full:
                    continue  # the worker empties the queue without working it
        self._thread.join()
        self._error = None

    @property
    def alive(self) -> bool:
        """The worker thread still runs."""
        return self._thread.is_alive()
