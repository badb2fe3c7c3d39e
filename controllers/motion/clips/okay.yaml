# The hand's OKAY (thesis §10.6, program HAND, gesture OKAY): from the open hand the thumb and
# the index finger curl into a ring, their pads touching; the other three fingers are not in
# the clip and stay open.
# As HAND states a gesture, by its initial and final finger configurations — here in JOINTS,
# not fingertip positions, and on purpose: on this hand's geometry the thumb meets the index
# only with both curled over the palm, and on the way each tip passes over its own abduction
# axis (the index's tip above its knuckle, the thumb's near its base axis), where a tip-position
# task is singular — keyed as tips, the plan is refused there (the index's abduction would need
# 13 rad/s at 0.95 s; the thumb "changes IK branch" at 0.92 s).  So the final configuration is
# stated by its joints, found once by IK so that the tips touch: the tip points end 14.1 mm
# apart, the fingers' thickness (boxes 14–16 mm), pads touching (tests/controllers/motion/
# test_thesis_clips.py checks it by forward kinematics).  [deg] (abduction, proximal, middle,
# distal): index -11.5/87/87/26.9, thumb 82/87/87/45.6, every joint ≥ 6° inside its limits.
# In between: minimum jerk in joint space (rest to rest), checked for each finger's torque.
clip: okay
description: the hand's OKAY — thumb and index close into a ring, the other fingers open
joints: [thumb_abduction, thumb_proximal, thumb_middle, thumb_distal,
         index_abduction, index_proximal, index_middle, index_distal]
angle_unit: deg
interpolation: min_jerk
keys:
  - pose: {thumb_abduction: 0, thumb_proximal: 0, thumb_middle: 0, thumb_distal: 0,
           index_abduction: 0, index_proximal: 0, index_middle: 0, index_distal: 0}   # open
  - after: 1.6 s                                   # the ring: thumb and index pads touching
    pose: {thumb_abduction: 82, thumb_proximal: 87, thumb_middle: 87, thumb_distal: 45.6,
           index_abduction: -11.5, index_proximal: 87, index_middle: 87, index_distal: 26.9}
