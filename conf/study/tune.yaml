# @package _global_
# Tuning, once and the same way for every filter (docs/study.md): the scale of
# the random walk's std, on a recording that is not in the paper study (raising
# a hand, played back and forth to 6 s), budget 500, 10 runs.
runs: 10
budget: 500
mocap: ../shared/data/mocap
label: s${dynamics_scale}
sequences:
  raise_hand:
    {motion: "${mocap}/bandai-namco/dataset-2_raise-up-right-hand_normal_001.bvh",
     seconds: 6.0, loop: pingpong, fps: 15, preset: hard, seed: 5}
hydra:
  sweeper:
    params:
      data: raise_hand
      filter: condensation,qrs,partitioned,partitioned_qrs,apf
      dynamics_scale: 0.5,0.7,1.0,1.4,2.0
