# A nod for the Luxo lamp (joint conventions as in hop.yaml): the shade dips and comes back
# up with a little follow-through in the elbow; ends where it starts, so it loops.
clip: nod
description: Luxo nods yes
joints: [base_yaw, shoulder, elbow, head]
angle_unit: deg
interpolation: pchip
loop: true
keys:
  - pose: {base_yaw: 0, shoulder: 20, elbow: 50, head: -30}   # rest
  - after: 0.35 s                                                # shade down
    pose: {elbow: 56, head: -55}
  - after: 0.4 s                                                 # back up, a little past rest
    pose: {elbow: 48, head: -22}
  - after: 0.35 s                                                # settle to rest
    pose: {elbow: 50, head: -30}
    interpolation: min_jerk
