# @package _global_
# The study on the full data (issue 23): every class the shared recordings hold
# two or more takes of (../shared/data/README.md, "Study set by class"), each take
# played once, forward, over its whole length (fitness: the whole CMU takes, which
# begin and end on exercise boundaries of their labels, cmu/13_*.segments.json).
# The paper grid's two short walks (`walking`, `walking_cmu`) stay for comparison
# beside the two walks with a 90-degree turn that stay inside the rig's floor; the
# one-arm raise (1.9 s, not a wave) is left out. Hard preset, 15 fps, 30 runs in
# 3 renderings of 10, as `paper`; the paper grid's clips keep their seeds, so they
# render as in `paper`. About 2 200 frames in all (docs/study.md, "The full data").
runs: 30
renderings: 3
sequences:
  walking:          # Bandai-Namco straight walk, the 3 s all three cameras see whole (as in `paper`)
    {motion: "bandai-namco/dataset-1_walk_normal_001.bvh", start: 2.2,
     seconds: 3.0, fps: 15, preset: hard, seed: 1}
  walking_cmu:      # CMU 11_01, the walk-up to the soccer kick (as in `paper`)
    {motion: "cmu/11_01.amc", skeleton: "cmu/11.asf",
     seconds: 3.0, fps: 15, preset: hard, seed: 6}
  walking_turn_tired:    # Bandai-Namco tired walk with a 90-degree right turn, all 8.27 s
    {motion: "bandai-namco/dataset-2_walk-turn-right_exhausted_001.bvh",
     seconds: 8.2, fps: 15, preset: hard, seed: 21}
  walking_turn_elderly:  # Bandai-Namco slow walk with a 90-degree right turn, all 7.0 s
    {motion: "bandai-namco/dataset-2_walk-turn-right_elderly_010.bvh",
     seconds: 7.0, fps: 15, preset: hard, seed: 22}
  arm_waving:       # Bandai-Namco, waving the right hand, all 6.2 s (as in `paper`)
    {motion: "bandai-namco/dataset-2_wave-right-hand_normal_001.bvh",
     seconds: 6.2, fps: 15, preset: hard, seed: 2}
  arm_waving_youthful:   # Bandai-Namco, right arm overhead waving side to side, all 8.07 s
    {motion: "bandai-namco/dataset-2_wave-right-hand_youthful_005.bvh",
     seconds: 8.0, fps: 15, preset: hard, seed: 23}
  arm_waving_bye:   # Bandai-Namco, waving goodbye overhead, left hand on hip, all 7.07 s
    {motion: "bandai-namco/dataset-1_bye_masculinity_001.bvh",
     seconds: 7.0, fps: 15, preset: hard, seed: 24}
  pointing:         # Bandai-Namco guiding gesture, all 2.9 s (as in `paper`)
    {motion: "bandai-namco/dataset-1_guide_normal_001.bvh",
     seconds: 2.8, fps: 15, preset: hard, seed: 3}
  pointing_feminine:     # Bandai-Namco, arm out forward-right at 3.4-4.6 s, all 10 s
    {motion: "bandai-namco/dataset-1_guide_feminine_001.bvh",
     seconds: 10.0, fps: 15, preset: hard, seed: 25}
  pointing_old:     # Bandai-Namco, stooped guiding gesture, all 7.17 s
    {motion: "bandai-namco/dataset-1_guide_old_001.bvh",
     seconds: 7.1, fps: 15, preset: hard, seed: 26}
  fitness:          # CMU 13_30, all 20.5 s: jumping jacks, twist, knee raise, squat, jog (as in `paper`)
    {motion: "cmu/13_30.amc", skeleton: "cmu/01.asf",
     seconds: 20.5, fps: 15, preset: hard, seed: 4}
  fitness_13_31:    # CMU 13_31, all 25.1 s: twists, knee raises, toe touches, jog, arm circles, jumping jacks
    {motion: "cmu/13_31.amc", skeleton: "cmu/01.asf",
     seconds: 25.1, fps: 15, preset: hard, seed: 27}
  fitness_13_29:    # CMU 13_29, all 38.2 s: jumping jacks, twists, arm circles, toe touches, knee raises, squats
    {motion: "cmu/13_29.amc", skeleton: "cmu/01.asf",
     seconds: 38.2, fps: 15, preset: hard, seed: 28}
hydra:
  sweeper:
    params:
      data: walking,walking_cmu,walking_turn_tired,walking_turn_elderly,arm_waving,arm_waving_youthful,arm_waving_bye,pointing,pointing_feminine,pointing_old,fitness,fitness_13_31,fitness_13_29
      # torchhmc's own (filter=partitioned_annealed cues=all_edges) runs into a folder
      # of its own, as in docs/study.md
      filter: condensation,qrs,partitioned,partitioned_qrs,apf
      budget: 100,200,500,1000,2000
