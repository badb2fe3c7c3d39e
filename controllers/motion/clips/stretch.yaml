# A first Cartesian clip (the format: controllers/motion/clip_format.py, docs/motion.md):
# Luxo stretches — its head rises 4 cm and draws 2 cm back while the shade tips up, holds,
# and comes back down.  The head's path is keyed in space (shift: from where it was at the
# previous key); the shade's tilt is keyed on the head joint itself, which keeps its own
# joint-space interpolation while the IK finds base_yaw, shoulder and elbow at every 10 ms
# sample.  The lamp's virtual base translations stay at 0 (they are not in joints:).
clip: stretch
description: Luxo stretches up and settles (Cartesian keys of the head)
joints: [base_yaw, shoulder, elbow, head]
angle_unit: deg
interpolation: min_jerk          # straight lines in space, at rest at every key
step: 10 ms
keys:
  - pose: {base_yaw: 0, shoulder: 20, elbow: 50, head: -30}   # rest: the frames start here
  - after: 0.8 s                                                 # stretch up, drawn back
    frames:
      head: {shift: [-20 mm, 0, 40 mm]}
    pose: {head: -10}
  - after: 0.3 s                                                 # hold
    frames:
      head: {shift: [0, 0, 0]}
  - after: 0.9 s                                                 # back to rest
    frames:
      head: {shift: [20 mm, 0, -40 mm]}
    pose: {head: -30}
