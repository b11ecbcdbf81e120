# @package _global_
# Tuning, once and the same way for every filter (docs/study.md): the scale of
# the random walk's std, on a recording that is not in the paper study (CMU
# 01_01, playground: forward jumps and a turn, 6 s from 2 s on, where all
# three cameras see the subject whole), budget 500, 10 runs. Recordings: in
# `mocap` (default ../shared/data/mocap beside the repository).
runs: 10
budget: 500
label: s${dynamics_scale}
sequences:
  playground:
    {motion: "cmu/01_01.amc", skeleton: "cmu/01.asf", start: 2.0,
     seconds: 6.0, fps: 15, preset: hard, seed: 5}
hydra:
  sweeper:
    params:
      data: playground
      filter: condensation,qrs,partitioned,partitioned_qrs,apf
      dynamics_scale: 0.35,0.5,0.7,1.0,1.4,2.0,2.8
