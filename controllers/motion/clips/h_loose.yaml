# The hand's H_LOOSE (thesis §10.6, program HAND, gesture H_LOOSE): from the relaxed open hand
# to a loose hand — every finger gently curled, a little more from the index to the little
# finger, the thumb slightly in.
# Authored as HAND states a gesture — initial and final finger configurations: the start in
# joints (every flexion 10°, as okay.yaml: a straight finger is singular for its tip), the end
# as the five fingertips' positions (world [m]) with each finger's distal flexion keyed in
# joints (the finger's one redundant degree of freedom; the IK solves abduction, proximal and
# middle for the tip).  The tips move on minimum-jerk straight lines in space, the joints by
# IK every 10 ms.  The final tips are the forward kinematics of the loose configuration [deg]
# (abduction, proximal, middle, distal): thumb 10/20/20/10, index -3/20/25/15,
# middle 0/25/30/20, ring 3/30/35/22, little 6/35/40/25.
clip: h_loose
description: the hand's H_LOOSE — from open to a loose, relaxed curl of every finger
joints: [thumb_abduction, thumb_proximal, thumb_middle, thumb_distal,
         index_abduction, index_proximal, index_middle, index_distal,
         middle_abduction, middle_proximal, middle_middle, middle_distal,
         ring_abduction, ring_proximal, ring_middle, ring_distal,
         little_abduction, little_proximal, little_middle, little_distal]
angle_unit: deg
interpolation: min_jerk
keys:
  - pose: {thumb_abduction: 0, thumb_proximal: 10, thumb_middle: 10, thumb_distal: 10,
           index_abduction: 0, index_proximal: 10, index_middle: 10, index_distal: 10,
           middle_abduction: 0, middle_proximal: 10, middle_middle: 10, middle_distal: 10,
           ring_abduction: 0, ring_proximal: 10, ring_middle: 10, ring_distal: 10,
           little_abduction: 0, little_proximal: 10, little_middle: 10, little_distal: 10}  # relaxed open
  - after: 1.4 s
    frames:
      thumb_tip: {position: [0.003778, 0.052562, 0.008969]}
      index_tip: {position: [0.033899, 0.119397, 0.075657]}
      middle_tip: {position: [0.01, 0.110685, 0.084843]}
      ring_tip: {position: [-0.012763, 0.097729, 0.091659]}
      little_tip: {position: [-0.033412, 0.072466, 0.081164]}
    pose: {thumb_distal: 10, index_distal: 15, middle_distal: 20, ring_distal: 22,
           little_distal: 25}
