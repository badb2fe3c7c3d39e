# Luxo, the thesis' desk lamp (§10.4), on Feetech STS3215 servos (one serial adapter, e.g. the
# Waveshare/Feetech URT-1): base yaw, shoulder, elbow and head, plus the three virtual base
# translations (no servo).  No hardware: motiond --config luxo-feetech --sim
name: luxo-feetech
description: Luxo desk lamp — 4 STS3215 + 3 virtual base translations
loop:
  rate: 200 Hz
  status_rate: 5 Hz
  telemetry_rate: 50 Hz
buses:
  main:
    backend: feetech
    port: /dev/ttyUSB0        # better: /dev/motiond-luxo from the udev rules in docs/
    baud: 1000000
    latency: 1 ms
    timeout: 4 ms
servos:
  base_yaw: {id: 1, model: STS3215}
  shoulder: {id: 2, model: STS3215}
  elbow: {id: 3, model: STS3215}
  head: {id: 4, model: STS3215}
joints:
  base_yaw:
    servo: base_yaw
    offset: 0 deg
    direction: 1
    limits: {min: -150 deg, max: 150 deg, velocity: 260 deg/s, acceleration: 2000 deg/s^2, torque: 1.2 Nm}
    margin: 5 deg
  shoulder:
    servo: shoulder
    limits: {min: -90 deg, max: 90 deg, velocity: 260 deg/s, acceleration: 2000 deg/s^2, torque: 1.4 Nm}
    margin: 5 deg
  elbow:
    servo: elbow
    direction: -1
    limits: {min: -120 deg, max: 120 deg, velocity: 260 deg/s, acceleration: 2000 deg/s^2, torque: 1.4 Nm}
    margin: 5 deg
  head:
    servo: head
    limits: {min: -100 deg, max: 100 deg, velocity: 260 deg/s, acceleration: 3000 deg/s^2, torque: 0.9 Nm}
    margin: 5 deg
  base_x:
    kind: prismatic
    limits: {min: -1 m, max: 1 m, velocity: 1 m/s, acceleration: 20, force: 50}
  base_y:
    kind: prismatic
    limits: {min: -1 m, max: 1 m, velocity: 1 m/s, acceleration: 20, force: 50}
  base_z:
    kind: prismatic
    limits: {min: 0 m, max: 0.3 m, velocity: 2 m/s, acceleration: 20, force: 50}
safety:
  temperature: {derate: 60 C, shutdown: 70 C}
  voltage: {derate_below: 6.5 V, shutdown_below: 5.5 V, shutdown_above: 8.6 V}
  derate_floor: 0.3
  stale_after: 25 ms
  reboot: {attempts: 2, window: 10 s, settle: 100 ms}
# Inverse-dynamics feedforward (gravity, springs, inertia, payload from kinematics:) as goal
# offsets τ/K on the position-mode STS3215s (K ≈ 10 N·m/rad at P 32: with the springs at most
# 0.11 N·m over the clips' poses, 0.6° of sag to undo); 10° covers 1.74 N·m, room for a payload.
feedforward: {enabled: true, max_offset: 10 deg, ramp: 500 ms}
shutdown:
  park: {base_yaw: 0 deg, shoulder: -30 deg, elbow: 60 deg, head: -30 deg}
  park_duration: 1.5 s
  then: torque_off
  timeout: 4 s
watchdog:
  bus_watchdog: 0 ms        # STS3215 has no bus watchdog: SIGKILL leaves the last goal held
  port_retry: 500 ms
api:
  # socket: default $XDG_RUNTIME_DIR/motiond/<name>.sock, else /run/motiond/<name>.sock
  host: null     # 127.0.0.1 to also listen on TCP (another address needs a token)
  port: null
kinematics:                   # the lamp's geometry (docs/local-control.md, thesis §10.4)
  angle_unit: deg
  joints:
    base_x: {type: prismatic, virtual: true, origin: {axis: x}, limits: {lower: -1, upper: 1}}
    base_y: {type: prismatic, virtual: true, parent: base_x, origin: {axis: y},
             limits: {lower: -1, upper: 1}}
    base_z: {type: prismatic, virtual: true, parent: base_y, origin: {axis: z},
             limits: {lower: 0, upper: 0.3}}
    base_yaw:
      parent: base_z
      modified_dh: {d: 0.03}
      limits: {lower: -150, upper: 150, velocity: 260 deg/s, effort: 1.2 Nm}
      inertia: {mass: 300 g, com: [0, 0, -0.015], box: [0.10, 0.10, 0.03]}
    # Link masses are what an STS3215 lamp weighs: each arm link is two 150 mm bars with their
    # brackets (~22 g) plus the 55 g STS3215 at its far end (the elbow servo on the upper arm,
    # the head servo on the forearm), so its centre of mass sits at ~130 mm; the head is a
    # 3D-printed shade, an LED board and a horn bracket (35 g).
    shoulder:
      parent: base_yaw
      modified_dh: {alpha: -90, theta: -90}
      limits: {lower: -90, upper: 90, velocity: 260 deg/s, effort: 1.4 Nm}
      inertia: {mass: 77 g, com: [0.129, 0, 0], box: [0.15, 0.02, 0.02]}
      # θ −90°: q = 0 is the lower arm upright, + leans it forward (hop.yaml).  The lamp's
      # counterbalance spring pulls it back up: the least-squares fit −k·(q − rest) of gravity's
      # holding torque over hop's and nod's poses (shoulder −5…42°, elbow 22…88°) is k = 0.318
      # N·m/rad, rest = −19.7° (a 200 N/m spring on a 40 mm crank, k = k_s·r², 0.11 N·m upright).
      # Gravity's 0.24 N·m at rest (0.29 at the crouch) drops to at most 0.06 N·m over those
      # poses, 0.01 at rest.
      spring: {stiffness: 0.32, rest: -20}
      damping: 0.01
    elbow:
      parent: shoulder
      modified_dh: {a: 0.15}
      limits: {lower: -120, upper: 120, velocity: 260 deg/s, effort: 1.4 Nm}
      inertia: {mass: 75 g, com: [0.13, 0, 0], box: [0.15, 0.02, 0.02]}
      # A torsion spring at the elbow, relaxed with the arm straight (0.05 N·m/rad, ~0.9 mN·m
      # per degree): it carries the forearm and head as they fold on (0.04 of 0.15 N·m at rest).
      spring: {stiffness: 0.05, rest: 0}
      damping: 0.01
    head:
      parent: elbow
      modified_dh: {a: 0.15, alpha: 180}   # α 180°: + tilts the shade up (hop.yaml)
      limits: {lower: -100, upper: 100, velocity: 260 deg/s, effort: 0.9 Nm}
      inertia: {mass: 35 g, com: [0.03, 0, 0], box: [0.06, 0.05, 0.05]}
  frames:
    shade: {parent: head, xyz: [0.06, 0, 0]}   # the lamp's shade (payloads attach here)
clips:
  hop: builtin                # the JUMP's joint part, hand-keyed (controllers/motion/clips/)
  nod: builtin
  jump: builtin               # thesis §10.4 JUMP: the head's path, the virtual base_z rising
  walking: builtin            # WALKING: three hops forward (virtual base_x, base_z)
  shy: builtin                # SHY: backs away (virtual base_x, base_y), hides, peeks, returns
poses:
  rest: {base_yaw: 0 deg, shoulder: 20 deg, elbow: 50 deg, head: -30 deg}
targets:
  desk: [0.216, 0.043, 0.187]   # [m] where the lamp looks (ik.track(head, desk))
behaviour:
  description: idle, nod, hop, the thesis' JUMP, WALKING and SHY clips, look at the desk (IK of the head), rest
  inputs:
    client: [nod, hop, jump, walking, shy, look, rest, stop]
  machines:
    lamp:
      states: [Idle, Nodding, Hopping, Jumping, Walking, Shy, Looking]
      final: [Idle]
      vars:
        busy: bool                        # a motion of the lamp's own is running
      transitions:
        - "Idle -> Nodding on nod: busy := true, motion.play(nod)"
        - "Nodding -> Idle on finished(nod): busy := false"
        - "Nodding -> Idle on failed(nod): busy := false"
        - "Idle -> Hopping on hop: busy := true, motion.play(hop)"
        - "Hopping -> Idle on finished(hop): busy := false"
        - "Hopping -> Idle on failed(hop): busy := false"
        - "Idle -> Jumping on jump: busy := true, motion.play(jump)"
        - "Jumping -> Idle on finished(jump): busy := false"
        - "Jumping -> Idle on failed(jump): busy := false"
        - "Idle -> Walking on walking: busy := true, motion.play(walking)"
        - "Walking -> Idle on finished(walking): busy := false"
        - "Walking -> Idle on failed(walking): busy := false"
        - "Idle -> Shy on shy: busy := true, motion.play(shy)"
        - "Shy -> Idle on finished(shy): busy := false"
        - "Shy -> Idle on failed(shy): busy := false"
        - "Idle -> Looking on look: ik.track(head, desk)"
        - "Looking -> Idle on rest: ik.stop(head), pose.goto(rest)"
        - "Looking -> Idle on failed(head): ik.stop(head)"   # the target went out of reach
        - "Nodding -> Idle on stop: busy := false, motion.stop()"
        - "Hopping -> Idle on stop: busy := false, motion.stop()"
        - "Jumping -> Idle on stop: busy := false, motion.stop()"
        - "Walking -> Idle on stop: busy := false, motion.stop()"
        - "Shy -> Idle on stop: busy := false, motion.stop()"
        - "Looking -> Idle on stop: ik.stop(head)"
        - "Nodding -> Idle on fault: busy := false, motion.stop()"
        - "Hopping -> Idle on fault: busy := false, motion.stop()"
        - "Jumping -> Idle on fault: busy := false, motion.stop()"
        - "Walking -> Idle on fault: busy := false, motion.stop()"
        - "Shy -> Idle on fault: busy := false, motion.stop()"
        - "Looking -> Idle on fault: ik.stop(head)"
  never:
    - "lamp == Idle and lamp.busy"        # back at rest, no motion of ours is left running
    - "lamp == Looking and lamp.busy"     # never play a clip while tracking with IK
    - "lamp != Idle and lamp != Looking and not lamp.busy"   # a clip state always has its clip
  always_can_reach: "lamp == Idle"
