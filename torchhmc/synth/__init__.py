"""The synth stage: one recording (motion capture or a built-in motion) rendered into
one sequence folder with ground truth (synthesis.py)."""
