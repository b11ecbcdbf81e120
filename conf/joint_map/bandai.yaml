# Bandai-Namco Research Motion dataset, BVH with position channels on every joint.
# A BVH joint's position is where its bone starts (LowerLeg_L = the knee).
# Units: centimetres. The head's and hands' End Sites mostly sit on their
# joint (offset 0), so the head's top and middle and the hand points are
# extrapolated along the neck and the forearm (weights summing to 1): estimates
# to a few cm, made to match the body model (head top ~30 cm above the shoulder
# line, hand 8 cm past the wrist).
family: bandai
licence: "Bandai-Namco-Research-Motiondataset, CC BY-NC 4.0 (non-commercial use only)"
scale: 0.01           # metres per file unit (cm)
up: y
joints:
  pelvis: [UpperLeg_L, UpperLeg_R]    # hip centre; joint_Root is on the floor
  thorax: Neck                        # base of the neck, 3.5 cm above the shoulder line
  head_top: {Head: 4.0, Neck: -3.0}   # 3 neck lengths (~19 cm) above the Head joint
  l_shoulder: UpperArm_L              # Shoulder_L is the clavicle's start
  l_elbow: LowerArm_L
  l_wrist: Hand_L
  r_shoulder: UpperArm_R
  r_elbow: LowerArm_R
  r_wrist: Hand_R
  l_hip: UpperLeg_L
  l_knee: LowerLeg_L
  l_ankle: Foot_L
  r_hip: UpperLeg_R
  r_knee: LowerLeg_R
  r_ankle: Foot_R
  head: {Head: 2.5, Neck: -1.5}       # ~10 cm below head_top
  l_hand: {Hand_L: 1.35, LowerArm_L: -0.35}   # ~8 cm past the wrist on the forearm's line
  r_hand: {Hand_R: 1.35, LowerArm_R: -0.35}
