# The L-3 arm's PICK-AND-PLACE program (thesis §10.3 geometry, configs/arm.yaml): from the ready
# pose the tool goes above a part at [0.15, 0.035] m, opens the gripper, approaches straight
# down 30 mm, closes on it, retreats straight up, carries it 70 mm over to [0.15, -0.035] m,
# approaches down, opens, retreats up and goes back to ready, closing the gripper.
# Authored as the tool's path (minimum-jerk straight lines, at rest at every key) and the
# gripper's opening in joints (0° closed, 60° open, 15° holding); the wrist pitch is keyed in
# joints (-65° while it works, back to -30° at ready), so the IK solves waist, shoulder and
# elbow for the tool's position.  The grasp is 85 mm above the desk (a part on a stand or the
# neck of a bottle): lower, the forearm's 15 mm capsule breaks the desk's 10 mm clearance —
# with its wrist tipped down, the L-3's wrist joint is below its tool point (tests/
# controllers/motion/test_thesis_clips.py checks every link against obstacles:).
clip: pick
description: the arm picks an object up, carries it 120 mm and puts it down (approach, retreat)
joints: [waist, shoulder, elbow, wrist_pitch, gripper]
angle_unit: deg
interpolation: min_jerk
keys:
  - pose: {waist: 0, shoulder: -20, elbow: 60, wrist_pitch: -30, gripper: 0}   # ready
  - after: 1.0 s                                   # above the object, gripper open
    frames: {tool: {position: [0.15, 0.035, 0.115]}}
    pose: {wrist_pitch: -65, gripper: 60}
  - after: 0.6 s                                   # approach: straight down 30 mm
    frames: {tool: {shift: [0, 0, -30 mm]}}
  - after: 0.6 s                                   # grasp
    frames: {tool: {shift: [0, 0, 0]}}
    pose: {gripper: 15}
  - after: 0.6 s                                   # retreat: straight up 30 mm
    frames: {tool: {shift: [0, 0, 30 mm]}}
  - after: 1.2 s                                   # carry: above the place
    frames: {tool: {position: [0.15, -0.035, 0.115]}}
  - after: 0.6 s                                   # approach: straight down 30 mm
    frames: {tool: {shift: [0, 0, -30 mm]}}
  - after: 0.6 s                                   # release
    frames: {tool: {shift: [0, 0, 0]}}
    pose: {gripper: 60}
  - after: 0.6 s                                   # retreat: straight up 30 mm
    frames: {tool: {shift: [0, 0, 30 mm]}}
  - after: 1.0 s                                   # back to ready, the gripper closed
    frames: {tool: {position: [0.199786, 0, 0.085854]}}
    pose: {wrist_pitch: -30, gripper: 0}
