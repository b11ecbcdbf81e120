"""Tiny motion capture files shared by the reader tests and the readers' fuzzing."""

# A root and a chain of two bones along +x. arm's frame is turned 90 deg about z,
# so its rx turns about the world's y; hand adds a length dof.
ASF = """# tiny
:version 1.10
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name arm
     direction 1 0 0
     length 2
     axis 0 0 90 XYZ
    dof rx
    limits (-180.0 180.0)
  end
  begin
     id 2
     name hand
     direction 1 0 0
     length 1
     axis 0 0 0 XYZ
    dof rz l
  end
:hierarchy
  begin
    root arm
    arm hand
  end
"""

AMC = """:FULLY-SPECIFIED
:DEGREES
1
root 0 0 0 0 0 0
arm 0
hand 0 0
2
root 1 2 3 0 0 0
arm 90
hand 0 0.5
3
root 0 0 0 0 0 90
arm 0
hand 90 0
"""
