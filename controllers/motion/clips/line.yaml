# The L-3 arm's LINE program (thesis §10.3 geometry, configs/arm.yaml): from the ready pose the
# tool goes to the line's start, draws a 100 mm straight line across the front of the arm, 160 mm
# out and 90 mm above the desk, in 2 s, and goes back to ready.
# Authored as the tool's path: three minimum-jerk segments, each a straight line in space at
# rest at both ends.  The wrist pitch is keyed in joints — tipped to -60° on the way to the
# line, held there, back to the ready pose's -30° on the way back — so the IK solves waist,
# shoulder and elbow for the tool's position (a free wrist lets the arm drift along its
# redundancy: it ends on the other elbow branch).  With the wrist fixed the arm reaches a band
# only ~16 mm deep at each height (its elbow up, within ±95°): the line is in it, and high
# enough that the forearm clears the desk, and short enough that it clears the block of
# obstacles: (every link's 15 mm capsule, their 10 mm clearances).
clip: line
description: the arm's tool draws a 100 mm straight line across its front
joints: [waist, shoulder, elbow, wrist_pitch]
angle_unit: deg
interpolation: min_jerk
keys:
  - pose: {waist: 0, shoulder: -20, elbow: 60, wrist_pitch: -30}     # ready
  - after: 1.0 s                                                     # to the line's start
    frames: {tool: {position: [0.16, -0.05, 0.09]}}
    pose: {wrist_pitch: -60}
  - after: 2.0 s                                                     # the line
    frames: {tool: {position: [0.16, 0.05, 0.09]}}
  - after: 1.0 s                                                     # back to ready
    frames: {tool: {position: [0.199786, 0, 0.085854]}}
    pose: {wrist_pitch: -30}
