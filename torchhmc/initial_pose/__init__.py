"""The tracker's first stage: the subject's body and the pose tracking starts from.

choice.py (``init``: ground_truth, file or auto; :func:`~torchhmc.initial_pose.choice.
resolve_init`, ``INIT_MODES``), auto_search.py (``init=auto``: the first pose found in
the images: hull, body scale, annealed search; ``SearchKnobs``), truth_fit.py (the
body's fit to the ground truth, once per sequence, stored beside it: ``TruthFits``),
progress.py (what these long start-up steps say while they run). The stage stands
below torchhmc.pipeline, which builds the tracker on it.
"""
