# CMU motion capture database, BVH conversion (joint names Hips, LeftUpLeg, ...).
# A BVH joint's position is where its bone starts (LeftLeg = the knee).
# Units: one file unit is the CMU ASF unit, 1/0.45 inch; the same take read
# from 01.asf + 01_01.amc puts the legs within 1e-6 mm of this file's at this scale.
# This conversion has no bone for the ASF's "thorax" (11.7 cm for subject 01):
# everything from the neck up, arms included, sits that much lower than in the
# ASF/AMC. Prefer the ASF/AMC of a take where both exist.
family: cmu_bvh
licence: "CMU Graphics Lab Motion Capture Database: free for all uses, no resale"
scale: 0.0564444444   # metres per file unit = 0.0254 / 0.45
up: y
joints:
  pelvis: [LeftUpLeg, RightUpLeg]     # hip centre: the root sits ~10 cm above the hips
  thorax: Neck1                       # base of the neck, 2 cm above the shoulder line
  head_top: Head_end
  l_shoulder: LeftArm                 # LeftShoulder is the clavicle's start, on the spine
  l_elbow: LeftForeArm
  l_wrist: LeftHand
  r_shoulder: RightArm
  r_elbow: RightForeArm
  r_wrist: RightHand
  l_hip: LeftUpLeg                    # LHipJoint is the root's position
  l_knee: LeftLeg
  l_ankle: LeftFoot
  r_hip: RightUpLeg
  r_knee: RightLeg
  r_ankle: RightFoot
  head: Head                          # 10 cm below Head_end: the head's middle
  # The ASF's wrist bone (half a forearm long, twist only) is missing here:
  # half a forearm past the wrist along the forearm is that bone's end.
  l_hand: {LeftHand: 1.5, LeftForeArm: -0.5}
  r_hand: {RightHand: 1.5, RightForeArm: -0.5}
