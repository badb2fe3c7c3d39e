# The L-3 arm's CIRCLE program (thesis §10.3 geometry, configs/arm.yaml): from the ready pose
# the tool goes to the circle and draws a circle of radius 20 mm on a board leaning back 30°
# in front of the arm — centre [0.16, 0, 0.105] m, in the plane spanned by y and
# (-sin 30°, 0, cos 30°) — once in 4 s (31 mm/s), then goes back to ready.
# Authored as the tool's path: the circle is 24 keys 15° apart (the first on the +y side,
# level with the centre) on a C² cubic curve through them — a run of cubic keys, at rest where
# it starts and ends; over the circle's middle half the curve is within 2 µm of it, it pulls
# in by up to 0.1 mm over the first and last 30° where it starts from and comes to rest
# (scipy's clamped spline gives the same; tests/controllers/motion/test_thesis_clips.py).
# Getting on and off the circle: minimum-jerk straight lines.  The wrist pitch is keyed in
# joints (-60° on the circle, as in line.yaml), so the IK solves waist, shoulder and elbow for
# the tool's position.  The board leans back because the band the arm reaches with its wrist
# fixed comes nearer as it rises; a vertical circle leaves it.
clip: circle
description: the arm's tool draws a 20 mm circle on a board leaning back in front of it
joints: [waist, shoulder, elbow, wrist_pitch]
angle_unit: deg
keys:
  - pose: {waist: 0, shoulder: -20, elbow: 60, wrist_pitch: -30}     # ready
  - after: 0.8 s                                                     # onto the circle
    frames: {tool: {position: [0.16, 0.02, 0.105]}}
    pose: {wrist_pitch: -60}
    interpolation: min_jerk
  - {after: 0.166667 s, frames: {tool: {position: [0.157412, 0.019319, 0.109483]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.155000, 0.017321, 0.113660]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.152929, 0.014142, 0.117247]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.151340, 0.010000, 0.120000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.150341, 0.005176, 0.121730]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.150000, 0.000000, 0.122321]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.150341, -0.005176, 0.121730]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.151340, -0.010000, 0.120000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.152929, -0.014142, 0.117247]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.155000, -0.017321, 0.113660]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.157412, -0.019319, 0.109483]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.160000, -0.020000, 0.105000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.162588, -0.019319, 0.100517]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.165000, -0.017321, 0.096340]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.167071, -0.014142, 0.092753]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.168660, -0.010000, 0.090000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.169659, -0.005176, 0.088270]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.170000, -0.000000, 0.087679]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.169659, 0.005176, 0.088270]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.168660, 0.010000, 0.090000]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.167071, 0.014142, 0.092753]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.165000, 0.017321, 0.096340]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.162588, 0.019319, 0.100517]}}, interpolation: cubic}
  - {after: 0.166667 s, frames: {tool: {position: [0.160000, 0.020000, 0.105000]}}, interpolation: cubic}
  - after: 0.8 s                                                     # back to ready
    frames: {tool: {position: [0.199786, 0, 0.085854]}}
    pose: {wrist_pitch: -30}
    interpolation: min_jerk
