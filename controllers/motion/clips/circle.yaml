# The L-3 arm's CIRCLE program (thesis §10.3 geometry, configs/arm.yaml): from the ready pose
# the tool goes to the circle and draws a circle of radius 30 mm in the vertical plane 160 mm
# in front of the arm (a whiteboard), centred 70 mm above the desk, once in 4 s (47 mm/s),
# then goes back to ready.
# Authored as the tool's path: the circle is 24 keys 15° apart on a C² cubic curve through them
# (a run of cubic keys, at rest where the run starts and ends, at its first point, on the
# right); between the keys the curve stays within a few hundredths of a millimetre of the
# circle, except in the run's first and last 15°, where it starts from and comes to rest
# (tests/controllers/motion/test_thesis_clips.py measures both).  Getting on and off the
# circle: minimum-jerk straight lines.  The wrist pitch is keyed in joints (-70° on the
# circle, as in line.yaml), so the IK solves waist, shoulder and elbow for the tool's
# position; the plane is where the arm reaches with its elbow up (the tool 150–168 mm out).
clip: circle
description: the arm's tool draws a 30 mm circle on a vertical plane in front of it
joints: [waist, shoulder, elbow, wrist_pitch]
angle_unit: deg
keys:
  - pose: {waist: 0, shoulder: -20, elbow: 60, wrist_pitch: -30}     # ready
  - after: 0.8 s                                                     # onto the circle
    frames: {tool: {position: [0.16, 0.03, 0.07]}}
    pose: {wrist_pitch: -70}
    interpolation: min_jerk
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.028978, 0.077765]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.025981, 0.085000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.021213, 0.091213]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.015000, 0.095981]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.007765, 0.098978]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.000000, 0.100000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.007765, 0.098978]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.015000, 0.095981]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.021213, 0.091213]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.025981, 0.085000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.028978, 0.077765]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.030000, 0.070000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.028978, 0.062235]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.025981, 0.055000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.021213, 0.048787]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.015000, 0.044019]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.007765, 0.041022]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, -0.000000, 0.040000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.007765, 0.041022]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.015000, 0.044019]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.021213, 0.048787]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.025981, 0.055000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.028978, 0.062235]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.16, 0.030000, 0.070000]}}, interpolation: cubic}
  - after: 0.8 s                                                     # back to ready
    frames: {tool: {position: [0.199786, 0, 0.085854]}}
    pose: {wrist_pitch: -30}
    interpolation: min_jerk
