"""Thin Hydra entry points: config -> settings -> library.

Importing this package puts idle OpenMP workers to sleep rather than spin
(:func:`torchhmc.threads.quiet_waiting`); it runs here, before any app module
imports torch or numba, because their OpenMP runtimes read it when loaded.
"""

from torchhmc.threads import quiet_waiting

quiet_waiting()
