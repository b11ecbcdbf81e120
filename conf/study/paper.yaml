# @package _global_
# The paper's study (section 4): five filters, 30 runs, 100 to 2000 likelihood
# evaluations per frame, on walking, arm waving, pointing and fitness rendered
# from the recordings in `mocap` (default: ../shared/data/mocap beside the
# repository; motion and skeleton paths below are inside it) with the hard preset.
# Every clip is played once, forward (no back and forth), and each motion class
# takes every recording of it the shared data holds (docs/study.md, "The
# recordings"): two for walking and two for arm waving; pointing and fitness
# have one each. 15 fps (every other frame of the 30 fps recordings).
# renderings: the 30 runs in 3 blocks of 10, each block on its own rendering
# of the clip (subject, clothes, sensor noise from seed, seed + 1000, seed + 2000)
# with its own random streams; every filter's run r sees the same rendering.
# The first grid (clips played back and forth to 10 s) is paper_pingpong.yaml.
runs: 30
renderings: 3
sequences:
  walking:        # Bandai-Namco walk, the 3 s all three cameras see whole (the take crosses 8 m)
    {motion: "bandai-namco/dataset-1_walk_normal_001.bvh", start: 2.2,
     seconds: 3.0, fps: 15, preset: hard, seed: 1}
  walking_cmu:    # CMU 11_01, the walk-up to the soccer kick (1.5 m of the 3 m the take crosses)
    {motion: "cmu/11_01.amc", skeleton: "cmu/11.asf",
     seconds: 3.0, fps: 15, preset: hard, seed: 6}
  arm_waving:     # Bandai-Namco, waving the right hand, all 6.2 s
    {motion: "bandai-namco/dataset-2_wave-right-hand_normal_001.bvh",
     seconds: 6.2, fps: 15, preset: hard, seed: 2}
  arm_raising:    # Bandai-Namco, raising the right hand, all 2 s
    {motion: "bandai-namco/dataset-2_raise-up-right-hand_normal_001.bvh",
     seconds: 1.9, fps: 15, preset: hard, seed: 7}
  pointing:       # Bandai-Namco guiding / pointing gesture, all 2.9 s
    {motion: "bandai-namco/dataset-1_guide_normal_001.bvh",
     seconds: 2.8, fps: 15, preset: hard, seed: 3}
  fitness:        # CMU 13_30, all 20.5 s: jumping jacks, twist, knee raise, squat, jog
    {motion: "cmu/13_30.amc", skeleton: "cmu/01.asf",
     seconds: 20.5, fps: 15, preset: hard, seed: 4}
hydra:
  sweeper:
    params:
      data: walking,walking_cmu,arm_waving,arm_raising,pointing,fitness
      # apf: conf/filter/apf.yaml, Deutscher and Reid's form [4] (adaptive diffusion,
      # crossover, survival 0.5); the fixed sqrt(0.5) decay is filter=apf_bodytrack
      filter: condensation,qrs,partitioned,partitioned_qrs,apf
      budget: 100,200,500,1000,2000
