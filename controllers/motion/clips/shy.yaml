# Luxo's SHY (thesis §10.4, clip SHY.OUT): startled, the lamp shrinks back and turns away —
# its virtual base slides 30 mm back and 20 mm aside (base_x, base_y; no servo moves them) while
# the head pulls in toward the body, drops and turns 30° away, the shade hiding; it holds,
# peeks back round, hides again quickly, and slowly comes back to where it stood.
# Authored as the head's path in the world (absolute positions: the hiding and peeking spots
# are stated as where the head is, radius / turn / height about the base below) and the base's
# translations; the IK finds base_yaw, shoulder and elbow, the shade's tilt is keyed on the
# head joint.  On the fixed-base lamp the servos perform the turn, the shrink and the shade's
# hiding; the exported poses show the lamp backing away.  Joint conventions: hop.yaml.
#   hiding:  base (-30, -20, 0) mm; head 150 mm out at a 30° turn, 20 mm below rest
#   peeking: head 170 mm out at a 10° turn, 8 mm below rest
clip: shy
description: Luxo's SHY — backs away and hides its shade, peeks, hides, comes back
joints: [base_x, base_y, base_yaw, shoulder, elbow, head]
angle_unit: deg
keys:
  - pose: {base_x: 0, base_y: 0, base_yaw: 0, shoulder: 20, elbow: 50, head: -30}   # rest
  - after: 0.6 s                                   # startle: back away, turn, hide the shade
    frames: {head: {position: [0.099904, 0.055, 0.202257]}}
    pose: {base_x: -30 mm, base_y: -20 mm, head: -70}
  - after: 0.7 s                                   # hold, hidden
    frames: {head: {shift: [0, 0, 0]}}
  - after: 0.9 s                                   # peek back round
    frames: {head: {position: [0.137417, 0.009520, 0.214257]}}
    pose: {head: -35}
  - after: 0.4 s                                   # hold, looking
    frames: {head: {shift: [0, 0, 0]}}
  - after: 0.35 s                                  # hide again, quickly
    frames: {head: {position: [0.099904, 0.055, 0.202257]}}
    pose: {head: -70}
  - after: 0.6 s                                   # hold
    frames: {head: {shift: [0, 0, 0]}}
  - after: 1.4 s                                   # come back, slowly, to where it stood
    frames: {head: {position: [0.192257, 0, 0.222257]}}
    pose: {base_x: 0, base_y: 0, head: -30}
