# Luxo's JUMP (thesis §10.4, program LUXO, clip JUMP.OUT), authored as the thesis authored it:
# a path of the head in space and the lamp's virtual base translation base_z (no servo moves
# it).  The step-by-step authoring of this clip is docs/motion.md, "Authoring a Cartesian clip".
#
# The IK follows the head's path *relative to the rising base*: while the base leaves the desk
# by 50 mm the head rises 90 mm, so the arm stretches by the difference (40 mm: standing, the
# lamp at rest is 28 mm short of its full 300 mm reach).  On the fixed-base
# lamp base_z is not played: the four servos perform the crouch, the stretch, the squash and
# the settle; `motiond export luxo jump --poses jump.json` shows the whole hop, base included.
# Joint conventions: hop.yaml.  Peaks 4.1 rad/s and 31 rad/s² (the Feetech lamp: 4.5 rad/s).
clip: jump
description: Luxo's JUMP — crouch, spring with the base leaving the desk, land, settle
joints: [base_z, base_yaw, shoulder, elbow, head]
angle_unit: deg
keys:
  - pose: {base_z: 0, base_yaw: 0, shoulder: 20, elbow: 50, head: -30}   # rest
  - after: 0.6 s                                   # crouch (anticipation), the shade looks down
    frames: {head: {shift: [0, 0, -30 mm]}}
    pose: {head: -50}
  - after: 0.4 s                                   # spring: the base leaves the desk by 50 mm
    frames: {head: {shift: [10 mm, 0, 90 mm]}}
    pose: {base_z: 50 mm, head: 0}
  - after: 0.5 s                                   # land: the base is down, the head squashes
    frames: {head: {shift: [-10 mm, 0, -80 mm]}}
    pose: {base_z: 0, head: -45}
  - after: 1.1 s                                   # settle: the head back at its rest position
    frames: {head: {position: [0.192257, 0, 0.222257]}}
    pose: {head: -30}
