# The L-3 arm's PICK-AND-PLACE program (thesis §10.3 geometry, configs/arm.yaml): from the ready
# pose the tool goes above an object on the desk at [0.15, 0.05] m, opens the gripper,
# approaches straight down 50 mm, closes on it, retreats straight up, carries it over to
# [0.155, -0.04] m (clear of the block of obstacles: at y < -0.085 m), approaches down, opens,
# retreats up and goes back to ready, closing the gripper.
# Authored as the tool's path (minimum-jerk straight lines, at rest at every key) and the
# gripper's opening in joints (0° closed, 60° open, 15° holding a 3 cm object); the wrist
# pitch is keyed in joints (-70° while it works, as in line.yaml; back to -30° at ready), so
# the IK solves waist, shoulder and elbow for the tool's position.  The tool's point (between
# the fingers) goes 35 mm above the desk at the grasp: the object's middle.
clip: pick
description: the arm picks an object up, carries it 120 mm and puts it down (approach, retreat)
joints: [waist, shoulder, elbow, wrist_pitch, gripper]
angle_unit: deg
interpolation: min_jerk
keys:
  - pose: {waist: 0, shoulder: -20, elbow: 60, wrist_pitch: -30, gripper: 0}   # ready
  - after: 1.0 s                                   # above the object, gripper open
    frames: {tool: {position: [0.15, 0.05, 0.085]}}
    pose: {wrist_pitch: -70, gripper: 60}
  - after: 0.6 s                                   # approach: straight down 50 mm
    frames: {tool: {shift: [0, 0, -50 mm]}}
  - after: 0.6 s                                   # grasp
    frames: {tool: {shift: [0, 0, 0]}}
    pose: {gripper: 15}
  - after: 0.6 s                                   # retreat: straight up 50 mm
    frames: {tool: {shift: [0, 0, 50 mm]}}
  - after: 1.2 s                                   # carry: above the place
    frames: {tool: {position: [0.155, -0.04, 0.085]}}
  - after: 0.6 s                                   # approach: straight down 50 mm
    frames: {tool: {shift: [0, 0, -50 mm]}}
  - after: 0.6 s                                   # release
    frames: {tool: {shift: [0, 0, 0]}}
    pose: {gripper: 60}
  - after: 0.6 s                                   # retreat: straight up 50 mm
    frames: {tool: {shift: [0, 0, 50 mm]}}
  - after: 1.0 s                                   # back to ready, the gripper closed
    frames: {tool: {position: [0.199786, 0, 0.085854]}}
    pose: {wrist_pitch: -30, gripper: 0}
