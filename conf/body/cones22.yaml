# The paper's body model: truncated cones on a kinematic tree, 22 DOF.
# Units: metres for lengths, translations and translation limits (limits_m);
# degrees for rotation limits in this file (limits_deg), radians inside torchhmc.
# Frames: world z up. In the zero rotation pose the person stands upright and
# faces +y, so +x is the person's right. A rotation DOF turns its segment about
# an axis of the segment's own frame ("x", "-y", ...), applied in the order listed.
name: cones22
description: >-
  10 truncated cones (torso, head, upper arms, forearms, thighs, shins) with
  root 6 + neck 2 + shoulders 3+3 + elbows 1+1 + hips 2+2 + knees 1+1 = 22 DOF.

dofs:
  - {name: root_tx, kind: translation, limits_m: [-5.0, 5.0]}
  - {name: root_ty, kind: translation, limits_m: [-5.0, 5.0]}
  - {name: root_tz, kind: translation, limits_m: [0.2, 2.5]}
  - {name: root_rz, kind: rotation, limits_deg: [-360, 360]}   # heading (yaw)
  - {name: root_rx, kind: rotation, limits_deg: [-90, 90]}     # lean forward (+) / back
  - {name: root_ry, kind: rotation, limits_deg: [-60, 60]}     # lean to the right (+)
  - {name: neck_flex, kind: rotation, limits_deg: [-40, 60]}   # nod forward (+)
  - {name: neck_yaw, kind: rotation, limits_deg: [-80, 80]}
  - {name: l_shoulder_flex, kind: rotation, limits_deg: [-60, 180]}   # arm forward (+)
  - {name: l_shoulder_abd, kind: rotation, limits_deg: [-30, 170]}    # arm out sideways (+)
  - {name: l_shoulder_twist, kind: rotation, limits_deg: [-90, 90]}
  - {name: l_elbow_flex, kind: rotation, limits_deg: [0, 150]}
  - {name: r_shoulder_flex, kind: rotation, limits_deg: [-60, 180]}
  - {name: r_shoulder_abd, kind: rotation, limits_deg: [-30, 170]}
  - {name: r_shoulder_twist, kind: rotation, limits_deg: [-90, 90]}
  - {name: r_elbow_flex, kind: rotation, limits_deg: [0, 150]}
  - {name: l_hip_flex, kind: rotation, limits_deg: [-30, 120]}        # thigh forward (+)
  - {name: l_hip_abd, kind: rotation, limits_deg: [-30, 60]}          # leg out sideways (+)
  - {name: l_knee_flex, kind: rotation, limits_deg: [0, 150]}         # shin back (+)
  - {name: r_hip_flex, kind: rotation, limits_deg: [-30, 120]}
  - {name: r_hip_abd, kind: rotation, limits_deg: [-30, 60]}
  - {name: r_knee_flex, kind: rotation, limits_deg: [0, 150]}

# origin: where the segment's frame sits in its parent's frame, metres, or
# "end" for the end of the parent's cone. The cone starts at the origin and
# runs `length` along `axis`, radius_start at the origin, radius_end at the far end.
segments:
  - name: torso
    parent: null
    origin: [0.0, 0.0, 0.0]
    translation: [root_tx, root_ty, root_tz]
    rotation: [[root_rz, z], [root_rx, -x], [root_ry, y]]
    cone: {axis: z, length: 0.52, radius_start: 0.14, radius_end: 0.15}
  - name: head
    parent: torso
    origin: end
    rotation: [[neck_yaw, z], [neck_flex, -x]]
    cone: {axis: z, length: 0.25, radius_start: 0.07, radius_end: 0.09}
  - name: l_upper_arm
    parent: torso
    origin: [-0.19, 0.0, 0.47]
    rotation: [[l_shoulder_flex, x], [l_shoulder_abd, y], [l_shoulder_twist, z]]
    cone: {axis: -z, length: 0.29, radius_start: 0.05, radius_end: 0.04}
  - name: l_forearm
    parent: l_upper_arm
    origin: end
    rotation: [[l_elbow_flex, x]]
    cone: {axis: -z, length: 0.26, radius_start: 0.04, radius_end: 0.03}
  - name: r_upper_arm
    parent: torso
    origin: [0.19, 0.0, 0.47]
    rotation: [[r_shoulder_flex, x], [r_shoulder_abd, -y], [r_shoulder_twist, -z]]
    cone: {axis: -z, length: 0.29, radius_start: 0.05, radius_end: 0.04}
  - name: r_forearm
    parent: r_upper_arm
    origin: end
    rotation: [[r_elbow_flex, x]]
    cone: {axis: -z, length: 0.26, radius_start: 0.04, radius_end: 0.03}
  - name: l_thigh
    parent: torso
    origin: [-0.09, 0.0, 0.0]
    rotation: [[l_hip_flex, x], [l_hip_abd, y]]
    cone: {axis: -z, length: 0.44, radius_start: 0.08, radius_end: 0.055}
  - name: l_shin
    parent: l_thigh
    origin: end
    rotation: [[l_knee_flex, -x]]
    cone: {axis: -z, length: 0.43, radius_start: 0.05, radius_end: 0.04}
  - name: r_thigh
    parent: torso
    origin: [0.09, 0.0, 0.0]
    rotation: [[r_hip_flex, x], [r_hip_abd, -y]]
    cone: {axis: -z, length: 0.44, radius_start: 0.08, radius_end: 0.055}
  - name: r_shin
    parent: r_thigh
    origin: end
    rotation: [[r_knee_flex, -x]]
    cone: {axis: -z, length: 0.43, radius_start: 0.05, radius_end: 0.04}

# Named points fixed to a segment: `along` metres along its cone axis from the
# origin ("end" for the far end), plus an optional `offset` in the segment frame.
points:
  pelvis: {segment: torso, along: 0.0}
  thorax: {segment: torso, along: end}
  head_top: {segment: head, along: end}
  head: {segment: head, along: 0.15}
  l_shoulder: {segment: l_upper_arm, along: 0.0}
  l_elbow: {segment: l_upper_arm, along: end}
  l_wrist: {segment: l_forearm, along: end}
  l_hand: {segment: l_forearm, along: 0.34}
  r_shoulder: {segment: r_upper_arm, along: 0.0}
  r_elbow: {segment: r_upper_arm, along: end}
  r_wrist: {segment: r_forearm, along: end}
  r_hand: {segment: r_forearm, along: 0.34}
  l_hip: {segment: l_thigh, along: 0.0}
  l_knee: {segment: l_thigh, along: end}
  l_ankle: {segment: l_shin, along: end}
  r_hip: {segment: r_thigh, along: 0.0}
  r_knee: {segment: r_thigh, along: end}
  r_ankle: {segment: r_shin, along: end}

# The 15 virtual markers of HumanEva's error, in this order in every output.
evaluation_joints: [pelvis, thorax, head_top, l_shoulder, l_elbow, l_wrist, r_shoulder, r_elbow,
                    r_wrist, l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle]

# Points the skin cue looks for in the images.
skin_points: [head, l_hand, r_hand]

# The paper's two partitions, in filtering order; together they hold every DOF once.
partitions:
  torso: [root_tx, root_ty, root_tz, root_rz, root_rx, root_ry]
  members: [neck_flex, neck_yaw, l_shoulder_flex, l_shoulder_abd, l_shoulder_twist, l_elbow_flex,
            r_shoulder_flex, r_shoulder_abd, r_shoulder_twist, r_elbow_flex, l_hip_flex, l_hip_abd,
            l_knee_flex, r_hip_flex, r_hip_abd, r_knee_flex]

# Other partition sets a filter may name (`partition_set` in conf/filter; "paper" is the
# one above). `limbs`: the torso and head first, then the legs, then each arm: limbs are
# nearly independent given the torso, so each gets its own stage (torchhmc's filter).
# `subtrees`: the torso and each subtree of the kinematic tree hung from it (head, each
# leg, each arm), the parts APF's crossover exchanges (`crossover_parts` in conf/filter).
partition_sets:
  limbs:
    torso: [root_tx, root_ty, root_tz, root_rz, root_rx, root_ry, neck_flex, neck_yaw]
    legs: [l_hip_flex, l_hip_abd, l_knee_flex, r_hip_flex, r_hip_abd, r_knee_flex]
    l_arm: [l_shoulder_flex, l_shoulder_abd, l_shoulder_twist, l_elbow_flex]
    r_arm: [r_shoulder_flex, r_shoulder_abd, r_shoulder_twist, r_elbow_flex]
  subtrees:
    torso: [root_tx, root_ty, root_tz, root_rz, root_rx, root_ry]
    head: [neck_flex, neck_yaw]
    l_leg: [l_hip_flex, l_hip_abd, l_knee_flex]
    r_leg: [r_hip_flex, r_hip_abd, r_knee_flex]
    l_arm: [l_shoulder_flex, l_shoulder_abd, l_shoulder_twist, l_elbow_flex]
    r_arm: [r_shoulder_flex, r_shoulder_abd, r_shoulder_twist, r_elbow_flex]

# Standing upright with the ankles 8 cm above the floor; DOFs not named are 0.
neutral_pose: {root_tz: 0.95}
