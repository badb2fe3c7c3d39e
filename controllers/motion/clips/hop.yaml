# Luxo's hop: the joint part of the thesis' JUMP (§10.4), hand-keyed, for a desk lamp on four
# servos.  jump.yaml is the JUMP itself, authored as the thesis did (the head's path and the
# virtual base rising); this clip stays in joint keys, the natural statement of a hop that
# never leaves the desk (docs/motion.md, the thesis clips).
#
# Joint conventions (angles from the lamp's rest pose, degrees):
#   base_yaw  turn of the base about the vertical, + to the left
#   shoulder  lower arm pitch from vertical, + leaning forward
#   elbow     upper arm relative to the lower arm, + folding the lamp down
#   head      shade relative to the upper arm, + tilting up
# In the thesis the hop also lifts the base (virtual translations p1x, p1y, p1z); a real
# lamp cannot leave the desk, so here the hop is its joint-space part: anticipation (look
# at the spot, crouch), a fast stretch with the head whipping up, a squash on "landing" with
# a small turn, and a settle back to rest.  Peaks stay under ~4.5 rad/s and ~60 rad/s² so a
# Dynamixel XL330 (≈ 6 rad/s) keeps up with the lamp's own weight.
clip: hop
description: Luxo hops (the JUMP's joint part) — crouch, spring up with a head whip, land, settle
joints: [base_yaw, shoulder, elbow, head]
angle_unit: deg
interpolation: pchip
keys:
  - pose: {base_yaw: 0, shoulder: 20, elbow: 50, head: -30}     # rest
  - after: 0.5 s                                                   # look at where to land
    pose: {head: -50}
    interpolation: min_jerk
  - after: 0.6 s                                                   # crouch (anticipation)
    pose: {shoulder: 40, elbow: 85, head: -60}
  - after: 0.2 s                                                   # hold the squash
    pose: {shoulder: 42, elbow: 88}
  - after: 0.45 s                                                  # spring: stretch up
    pose: {shoulder: 0, elbow: 30, head: 5}
  - after: 0.25 s                                                  # apex, head whips up
    pose: {base_yaw: 10, shoulder: -5, elbow: 22, head: 15}
  - after: 0.4 s                                                   # land: squash
    pose: {base_yaw: 15, shoulder: 32, elbow: 72, head: -40}
  - after: 0.5 s                                                   # recover
    pose: {base_yaw: 8, shoulder: 18, elbow: 48, head: -25}
  - after: 0.6 s                                                   # settle to rest
    pose: {base_yaw: 0, shoulder: 20, elbow: 50, head: -30}
    interpolation: min_jerk
