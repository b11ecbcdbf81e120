# CMU motion capture database, ASF/AMC (bone names lfemur, ltibia, ...).
# A bone's position is its end point (lfemur = the knee); "root" is the root.
# Units come from the ASF's ":units length" (1/0.45 inch for CMU): no scale here.
family: cmu_asf
licence: "CMU Graphics Lab Motion Capture Database: free for all uses, no resale"
up: y
joints:
  pelvis: [lhipjoint, rhipjoint]      # hip centre: the root sits ~10 cm above the hips
  thorax: lowerneck                   # base of the neck, 2 cm above the shoulder line
  head_top: head
  l_shoulder: lclavicle
  l_elbow: lhumerus
  l_wrist: lradius
  r_shoulder: rclavicle
  r_elbow: rhumerus
  r_wrist: rradius
  l_hip: lhipjoint
  l_knee: lfemur
  l_ankle: ltibia
  r_hip: rhipjoint
  r_knee: rfemur
  r_ankle: rtibia
  head: upperneck                     # 10 cm below the head's end: the head's middle
  l_hand: lwrist                      # 10 cm past the wrist on the forearm's line
  r_hand: rwrist
