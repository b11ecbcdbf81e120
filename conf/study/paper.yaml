# @package _global_
# The paper's study (section 4): five filters, 30 runs, 100 to 2000 likelihood
# evaluations per frame, on walking, arm waving, pointing and fitness rendered
# from the recordings in `mocap` (default: ../shared/data/mocap beside the
# repository; motion and skeleton paths below are inside it) with the hard preset.
# The recordings are 2.9 to 6.5 s long (fitness: 20 s): a clip is played back
# and forth up to 10 s. 15 fps (every other frame of the 30 fps recordings)
# keeps the whole grid to about 75 minutes on two cores (docs/study.md).
runs: 30
sequences:
  walking:      # the 3 s of the walk that all three cameras see whole
    {motion: "bandai-namco/dataset-1_walk_normal_001.bvh", start: 2.2, clip: 3.0,
     seconds: 10.0, loop: pingpong, fps: 15, preset: hard, seed: 1}
  arm_waving:
    {motion: "bandai-namco/dataset-2_wave-right-hand_normal_001.bvh",
     seconds: 10.0, loop: pingpong, fps: 15, preset: hard, seed: 2}
  pointing:
    {motion: "bandai-namco/dataset-1_guide_normal_001.bvh",
     seconds: 10.0, loop: pingpong, fps: 15, preset: hard, seed: 3}
  fitness:      # jumping jacks, then the twist
    {motion: "cmu/13_30.amc", skeleton: "cmu/01.asf",
     seconds: 10.0, fps: 15, preset: hard, seed: 4}
hydra:
  sweeper:
    params:
      data: walking,arm_waving,pointing,fitness
      # apf: conf/filter/apf.yaml, Deutscher and Reid's form [4] (adaptive diffusion,
      # crossover, survival 0.5); the fixed sqrt(0.5) decay is filter=apf_bodytrack
      filter: condensation,qrs,partitioned,partitioned_qrs,apf
      budget: 100,200,500,1000,2000
