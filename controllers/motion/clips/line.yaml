# The L-3 arm's LINE program (thesis §10.3 geometry, configs/arm.yaml): from the ready pose the
# tool goes to the line's start, draws a 120 mm straight line across the front of the arm, at
# 155 mm out and 60 mm above the desk, in 2 s, and goes back to ready.
# Authored as the tool's path: three minimum-jerk segments, each a straight line in space at
# rest at both ends.  The wrist pitch is keyed in joints — tipped to -70° on the way to the
# line, held there, back to the ready pose's -30° on the way back — so the IK solves waist,
# shoulder and elbow for the tool's position (a free wrist would let the arm drift along its
# redundancy and end on the other elbow branch); at -70° the line lies in the band the arm
# reaches with its elbow up (the tool 150–168 mm out at these heights).  The wrist roll and
# the gripper stay where they are.
clip: line
description: the arm's tool draws a 120 mm straight line across its front
joints: [waist, shoulder, elbow, wrist_pitch]
angle_unit: deg
interpolation: min_jerk
keys:
  - pose: {waist: 0, shoulder: -20, elbow: 60, wrist_pitch: -30}     # ready
  - after: 1.0 s                                                     # to the line's start
    frames: {tool: {position: [0.155, -0.06, 0.06]}}
    pose: {wrist_pitch: -70}
  - after: 2.0 s                                                     # the line
    frames: {tool: {position: [0.155, 0.06, 0.06]}}
  - after: 1.0 s                                                     # back to ready
    frames: {tool: {position: [0.199786, 0, 0.085854]}}
    pose: {wrist_pitch: -30}
