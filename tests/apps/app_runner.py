"""Run an app's entry point in this process, as its console script runs it.

A fresh ``python -m torchhmc.apps.X`` costs about 3 s of CPU before the app
does anything (torch, Hydra, numba's cache, OpenCV); the app tests make some
forty such calls. :func:`run_app` calls the same ``main`` with the same
command line (Hydra parses ``sys.argv``), catches the exit status and the
output, and puts back what the app changed in the process (the thread pools'
sizes), so a test reads the result as it would a subprocess's. Each app's
tests keep at least one real subprocess for the entry point itself.
"""

from __future__ import annotations

import importlib
import io
import os
import sys
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path

import cv2
import torch

from torchhmc.cues.counts_numba import numba


@dataclass(frozen=True)
class Finished:
    """What a finished app left: exit status and its output (as subprocess.run's)."""

    returncode: int
    stdout: str
    stderr: str


def run_app(module: str, *args: str, cwd: Path | None = None) -> Finished:
    """``python -m module *args`` (in folder ``cwd``), in this process."""
    main = importlib.import_module(module).main
    folder = Path.cwd()
    pools = torch.get_num_threads(), cv2.getNumThreads()
    numba_threads = numba.get_num_threads() if numba is not None else None
    out, err = io.StringIO(), io.StringIO()
    argv, sys.argv = sys.argv, [module, *args]
    code = 0
    try:
        if cwd is not None:
            os.chdir(cwd)
        with redirect_stdout(out), redirect_stderr(err):
            returned = main()  # an argparse app returns its status; a Hydra app exits
        code = returned if isinstance(returned, int) else 0
    except SystemExit as exc:  # the apps' status 2, Hydra's 1 on an error it reports
        code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    finally:
        sys.argv = argv
        os.chdir(folder)
        torch.set_num_threads(pools[0])
        cv2.setNumThreads(pools[1])
        if numba_threads is not None:
            numba.set_num_threads(numba_threads)
    return Finished(code, out.getvalue(), err.getvalue())
