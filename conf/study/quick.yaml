# @package _global_
# A first look in about a minute, and the study the test suite runs: every
# filter, two budgets, 5 runs, a 2 s built-in walk (no recording needed).
runs: 5
sequences:
  walk_builtin: {motion: walking, seconds: 2.0, fps: 25, preset: clean, seed: 0}
hydra:
  sweeper:
    params:
      data: walk_builtin
      filter: condensation,qrs,partitioned,partitioned_qrs,apf
      budget: 100,200
