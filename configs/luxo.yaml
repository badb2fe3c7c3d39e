# Luxo, the thesis' desk lamp (§10.4): base yaw, shoulder, elbow and head on four Dynamixel
# XL330-M288 servos on one U2D2 bus, plus the three virtual base translations (no servo)
# the kinematic model uses for hops.  Run it with no hardware: motiond --config luxo --sim
name: luxo
description: Luxo desk lamp — 4 XL330-M288 + 3 virtual base translations
loop:
  rate: 200 Hz
  status_rate: 5 Hz
  telemetry_rate: 50 Hz
buses:
  main:
    backend: dynamixel
    port: /dev/ttyUSB0        # better: /dev/motiond-luxo from the udev rules in docs/
    baud: 1000000
    protocol: 2.0
    latency: 1 ms
    timeout: 4 ms
servos:
  base_yaw: {id: 1, model: XL330-M288}
  shoulder: {id: 2, model: XL330-M288}
  elbow: {id: 3, model: XL330-M288}
  head: {id: 4, model: XL330-M288}
joints:
  base_yaw:
    servo: base_yaw
    offset: 0 deg
    direction: 1
    limits: {min: -150 deg, max: 150 deg, velocity: 360 deg/s, acceleration: 2000 deg/s^2, torque: 0.4 Nm}
    margin: 5 deg
  shoulder:
    servo: shoulder
    limits: {min: -90 deg, max: 90 deg, velocity: 300 deg/s, acceleration: 1450 deg/s^2, torque: 0.4 Nm}
    margin: 5 deg
  elbow:
    servo: elbow
    direction: -1
    limits: {min: -120 deg, max: 120 deg, velocity: 300 deg/s, acceleration: 2000 deg/s^2, torque: 0.4 Nm}
    margin: 5 deg
  head:
    servo: head
    limits: {min: -100 deg, max: 100 deg, velocity: 400 deg/s, acceleration: 3000 deg/s^2, torque: 0.3 Nm}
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
  voltage: {derate_below: 4.5 V, shutdown_below: 3.5 V, shutdown_above: 6.2 V}
  derate_floor: 0.3
  stale_after: 25 ms
  reboot: {attempts: 2, window: 10 s, settle: 100 ms}
# Inverse-dynamics feedforward (gravity, springs, inertia, payload from kinematics:) as goal
# offsets τ/K on the position-mode XL330s (K ≈ 1.2 N·m/rad at the default P gain: with the
# springs a joint holds at most 0.05 N·m over the clips' poses, 2.5° of sag uncorrected).  20°
# covers 0.42 N·m, the whole 0.4 N·m torque limit; 1 s fades it in without a lurch at torque-on.
feedforward: {enabled: true, max_offset: 20 deg, ramp: 1 s}
shutdown:
  park: {base_yaw: 0 deg, shoulder: -30 deg, elbow: 60 deg, head: -30 deg}
  park_duration: 1.5 s
  then: torque_off
  timeout: 4 s
watchdog:
  bus_watchdog: 100 ms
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
      limits: {lower: -150, upper: 150, velocity: 360 deg/s, effort: 0.5 Nm}
      inertia: {mass: 300 g, com: [0, 0, -0.015], box: [0.10, 0.10, 0.03]}
    # Link masses are what an XL330 lamp weighs: each arm link is two 150 mm bars with their
    # brackets (~20 g) plus the 18 g XL330 at its far end (the elbow servo on the upper arm,
    # the head servo on the forearm), so its centre of mass sits at ~105 mm; the head is a
    # 3D-printed shade, an LED board and a horn bracket (35 g).
    shoulder:
      parent: base_yaw
      modified_dh: {alpha: -90, theta: -90}
      limits: {lower: -90, upper: 90, velocity: 300 deg/s, effort: 0.4 Nm}
      inertia: {mass: 40 g, com: [0.105, 0, 0], box: [0.15, 0.02, 0.02]}
      # θ −90°: q = 0 is the lower arm upright, + leans it forward (hop.yaml).  The Luxo's
      # counterbalance spring pulls it back up: the least-squares fit −k·(q − rest) of gravity's
      # holding torque over hop's and nod's poses (shoulder −5…42°, elbow 22…88°) is k = 0.184
      # N·m/rad, rest = −22.0° (a 115 N/m spring on a 40 mm crank, k = k_s·r², 0.07 N·m upright).
      # Gravity's 0.15 N·m at rest (0.17 at the crouch) drops to at most 0.04 N·m over those
      # poses, 0.01 at rest.
      spring: {stiffness: 0.18, rest: -22}
      damping: 0.01
    elbow:
      parent: shoulder
      modified_dh: {a: 0.15}
      limits: {lower: -120, upper: 120, velocity: 300 deg/s, effort: 0.4 Nm}
      inertia: {mass: 38 g, com: [0.105, 0, 0], box: [0.15, 0.02, 0.02]}
      # A torsion spring at the elbow, relaxed with the arm straight (0.05 N·m/rad, ~0.9 mN·m
      # per degree): it carries the forearm and head as they fold on (0.04 of 0.10 N·m at rest).
      spring: {stiffness: 0.05, rest: 0}
      damping: 0.01
    head:
      parent: elbow
      modified_dh: {a: 0.15, alpha: 180}   # α 180°: + tilts the shade up (hop.yaml)
      limits: {lower: -100, upper: 100, velocity: 400 deg/s, effort: 0.3 Nm}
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
  arm_tool: [0.216, 0.043, 0.187]   # [m] the arm's tool, streamed by the network lamp_follows_arm; alone: the desk
behaviour:
  description: idle, nod, hop, the thesis' JUMP, WALKING and SHY clips, look at the desk (IK of the head), rest
  inputs:
    client: [nod, hop, jump, walking, shy, look, rest, stop, {arm_reaching: [start, stop]}]
    peers: [arm]                          # a network's other rig (configs/networks/lamp_follows_arm.yaml)
  machines:
    lamp:
      states: [Idle, Nodding, Hopping, Jumping, Walking, Shy, Looking, Following, Renewing]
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
        # following the arm's tool while the arm reaches (the network lamp_follows_arm): the arm
        # says start every 0.5 s while it reaches, so 1.5 s without a word ends the following
        - "Idle -> Following: arm_reaching?start, busy := true, ik.track(head, arm_tool)"
        - "Idle -> Idle: arm_reaching?stop"   # a stop for a start the lamp never took
        - "Following -> Renewing: arm_reaching?start"   # the arm still reaches: the 1.5 s start again
        - "Renewing -> Following"
        - "Following -> Idle: arm_reaching?stop, busy := false, ik.stop(head)"
        - "Following -> Idle after 1.5 s: busy := false, ik.stop(head)"
        - "Following -> Idle on lost(arm): busy := false, ik.stop(head)"   # the arm went silent: hold
        - "Following -> Idle on failed(head): busy := false, ik.stop(head)"
        - "Following -> Idle on stop: busy := false, ik.stop(head)"
        - "Following -> Idle on fault: busy := false, ik.stop(head)"
  never:
    - "lamp == Idle and lamp.busy"        # back at rest, no motion of ours is left running
    - "lamp == Looking and lamp.busy"     # never play a clip while tracking with IK
    - "lamp != Idle and lamp != Looking and not lamp.busy"   # a clip state always has its clip
  always_can_reach: "lamp == Idle"
