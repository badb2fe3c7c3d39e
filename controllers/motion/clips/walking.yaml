# Luxo's WALKING (thesis §10.4, clip WALKING.OUT): the lamp walks the way Luxo walks — three
# small hops forward.  Authored as paths: the virtual base (base_x forward, base_z up; no servo
# moves them) and the head in space.  Each hop: the base rises 25 mm and travels 20 mm, then
# comes down 20 mm further on; the head goes with it and, relative to the base, stretches
# 40 mm up from the crouch on the way up and sinks back on landing (shift = the base's move +
# the stretch).  On the fixed-base lamp the servos perform the crouch–stretch rhythm and the
# shade's bob; the exported poses show the lamp 120 mm further along the desk.
# Joint conventions: hop.yaml.
clip: walking
description: Luxo's WALKING — three hops forward (virtual base_x/base_z and the head's path)
joints: [base_x, base_z, base_yaw, shoulder, elbow, head]
angle_unit: deg
keys:
  - pose: {base_x: 0, base_z: 0, base_yaw: 0, shoulder: 20, elbow: 50, head: -30}   # rest
  - after: 0.5 s                                   # crouch, look ahead
    frames: {head: {shift: [0, 0, -20 mm]}}
    pose: {head: -45}
  # hop 1
  - after: 0.35 s                                   # up: base +20 mm x, +25 mm z; stretch 40 mm
    frames: {head: {shift: [20 mm, 0, 65 mm]}}
    pose: {base_x: 20 mm, base_z: 25 mm, head: -15}
  - after: 0.35 s                                   # down: base +20 mm x, -25 mm z; crouch again
    frames: {head: {shift: [20 mm, 0, -65 mm]}}
    pose: {base_x: 40 mm, base_z: 0, head: -45}
  # hop 2
  - after: 0.35 s
    frames: {head: {shift: [20 mm, 0, 65 mm]}}
    pose: {base_x: 60 mm, base_z: 25 mm, head: -15}
  - after: 0.35 s
    frames: {head: {shift: [20 mm, 0, -65 mm]}}
    pose: {base_x: 80 mm, base_z: 0, head: -45}
  # hop 3
  - after: 0.35 s
    frames: {head: {shift: [20 mm, 0, 65 mm]}}
    pose: {base_x: 100 mm, base_z: 25 mm, head: -15}
  - after: 0.35 s
    frames: {head: {shift: [20 mm, 0, -65 mm]}}
    pose: {base_x: 120 mm, base_z: 0, head: -45}
  - after: 0.8 s                                   # stand up: the rest pose, 120 mm along
    frames: {head: {position: [0.312257, 0, 0.222257]}}
    pose: {head: -30}
