# The five-fingered hand of the thesis (§10.6): four revolute joints per finger (ab/adduction,
# then three flexions; the thumb's base placement is rotated in the kinematic model), driven by
# 20 Dynamixel XC330-M288 servos on one bus.  No hardware: motiond --config hand --sim
name: hand
description: 5 fingers x 4 joints on 20 XC330-M288
loop:
  rate: 100 Hz
  status_rate: 2 Hz
  telemetry_rate: 50 Hz
buses:
  main:
    backend: dynamixel
    port: /dev/ttyUSB0
    baud: 1000000
    protocol: 2.0
    latency: 1 ms
    timeout: 6 ms
servos:
  thumb_abduction: {id: 1, model: XC330-M288}
  thumb_proximal: {id: 2, model: XC330-M288}
  thumb_middle: {id: 3, model: XC330-M288}
  thumb_distal: {id: 4, model: XC330-M288}
  index_abduction: {id: 5, model: XC330-M288}
  index_proximal: {id: 6, model: XC330-M288}
  index_middle: {id: 7, model: XC330-M288}
  index_distal: {id: 8, model: XC330-M288}
  middle_abduction: {id: 9, model: XC330-M288}
  middle_proximal: {id: 10, model: XC330-M288}
  middle_middle: {id: 11, model: XC330-M288}
  middle_distal: {id: 12, model: XC330-M288}
  ring_abduction: {id: 13, model: XC330-M288}
  ring_proximal: {id: 14, model: XC330-M288}
  ring_middle: {id: 15, model: XC330-M288}
  ring_distal: {id: 16, model: XC330-M288}
  little_abduction: {id: 17, model: XC330-M288}
  little_proximal: {id: 18, model: XC330-M288}
  little_middle: {id: 19, model: XC330-M288}
  little_distal: {id: 20, model: XC330-M288}
joints:
  thumb_abduction:
    servo: thumb_abduction
    limits: {min: -10 deg, max: 90 deg, velocity: 300 deg/s, acceleration: 3000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  thumb_proximal:
    servo: thumb_proximal
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  thumb_middle:
    servo: thumb_middle
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  thumb_distal:
    servo: thumb_distal
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  index_abduction:
    servo: index_abduction
    limits: {min: -25 deg, max: 25 deg, velocity: 300 deg/s, acceleration: 3000 deg/s^2, torque: 0.5 Nm}
    margin: 2 deg
  index_proximal:
    servo: index_proximal
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  index_middle:
    servo: index_middle
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  index_distal:
    servo: index_distal
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  middle_abduction:
    servo: middle_abduction
    limits: {min: -25 deg, max: 25 deg, velocity: 300 deg/s, acceleration: 3000 deg/s^2, torque: 0.5 Nm}
    margin: 2 deg
  middle_proximal:
    servo: middle_proximal
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  middle_middle:
    servo: middle_middle
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  middle_distal:
    servo: middle_distal
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  ring_abduction:
    servo: ring_abduction
    limits: {min: -25 deg, max: 25 deg, velocity: 300 deg/s, acceleration: 3000 deg/s^2, torque: 0.5 Nm}
    margin: 2 deg
  ring_proximal:
    servo: ring_proximal
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  ring_middle:
    servo: ring_middle
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  ring_distal:
    servo: ring_distal
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  little_abduction:
    servo: little_abduction
    limits: {min: -25 deg, max: 25 deg, velocity: 300 deg/s, acceleration: 3000 deg/s^2, torque: 0.5 Nm}
    margin: 2 deg
  little_proximal:
    servo: little_proximal
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  little_middle:
    servo: little_middle
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
  little_distal:
    servo: little_distal
    limits: {min: -5 deg, max: 95 deg, velocity: 400 deg/s, acceleration: 4000 deg/s^2, torque: 0.6 Nm}
    margin: 2 deg
safety:
  temperature: {derate: 60 C, shutdown: 70 C}
  voltage: {derate_below: 4.5 V, shutdown_below: 3.5 V, shutdown_above: 6.2 V}
  derate_floor: 0.3
  stale_after: 50 ms
  reboot: {attempts: 2, window: 10 s, settle: 100 ms}
# Inverse-dynamics feedforward (gravity, inertia, payload from kinematics:) as goal offsets
# τ/K on the position-mode XC330s (K ≈ 2.1 N·m/rad; a finger's own weight needs < 0.5°):
# 5° (0.19 N·m) leaves room for a held object and bounds what a wrong model can do.
feedforward: {enabled: true, max_offset: 5 deg, ramp: 500 ms}
shutdown:
  park: {thumb_abduction: 0 deg, thumb_proximal: 10 deg, thumb_middle: 10 deg, thumb_distal: 10 deg, index_abduction: 0 deg, index_proximal: 10 deg, index_middle: 10 deg, index_distal: 10 deg, middle_abduction: 0 deg, middle_proximal: 10 deg, middle_middle: 10 deg, middle_distal: 10 deg, ring_abduction: 0 deg, ring_proximal: 10 deg, ring_middle: 10 deg, ring_distal: 10 deg, little_abduction: 0 deg, little_proximal: 10 deg, little_middle: 10 deg, little_distal: 10 deg}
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
kinematics:                   # the hand of §10.6 (docs/local-control.md); the thumb's base rotated
  angle_unit: deg
  joints:
    palm:
      type: fixed
      origin: {xyz: [0, 0, 0.02]}
      inertia: {mass: 150 g, box: [0.09, 0.08, 0.02]}
    little_abduction:
      parent: palm
      origin: {xyz: [-0.03, 0.04, 0]}
      limits: {lower: -25, upper: 25, velocity: 300 deg/s, effort: 0.5 Nm}
      inertia: {mass: 2 g, com: [0.0, 0, 0], box: [0.01, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    little_proximal:
      parent: little_abduction
      origin: {rotation: [[0, 0, 1], [1, 0, 0], [0, 1, 0]]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 12 g, com: [0.018, 0, 0], box: [0.036, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    little_middle:
      parent: little_proximal
      origin: {xyz: [0.036, 0, 0]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 8 g, com: [0.012, 0, 0], box: [0.024, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    little_distal:
      parent: little_middle
      origin: {xyz: [0.024, 0, 0]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 5 g, com: [0.0088, 0, 0], box: [0.0176, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    ring_abduction:
      parent: palm
      origin: {xyz: [-0.01, 0.045, 0]}
      limits: {lower: -25, upper: 25, velocity: 300 deg/s, effort: 0.5 Nm}
      inertia: {mass: 2 g, com: [0.0, 0, 0], box: [0.01, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    ring_proximal:
      parent: ring_abduction
      origin: {rotation: [[0, 0, 1], [1, 0, 0], [0, 1, 0]]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 12 g, com: [0.0225, 0, 0], box: [0.045, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    ring_middle:
      parent: ring_proximal
      origin: {xyz: [0.045, 0, 0]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 8 g, com: [0.015, 0, 0], box: [0.03, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    ring_distal:
      parent: ring_middle
      origin: {xyz: [0.03, 0, 0]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 5 g, com: [0.011, 0, 0], box: [0.022, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    middle_abduction:
      parent: palm
      origin: {xyz: [0.01, 0.047, 0]}
      limits: {lower: -25, upper: 25, velocity: 300 deg/s, effort: 0.5 Nm}
      inertia: {mass: 2 g, com: [0.0, 0, 0], box: [0.01, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    middle_proximal:
      parent: middle_abduction
      origin: {rotation: [[0, 0, 1], [1, 0, 0], [0, 1, 0]]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 12 g, com: [0.0225, 0, 0], box: [0.045, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    middle_middle:
      parent: middle_proximal
      origin: {xyz: [0.045, 0, 0]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 8 g, com: [0.015, 0, 0], box: [0.03, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    middle_distal:
      parent: middle_middle
      origin: {xyz: [0.03, 0, 0]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 5 g, com: [0.011, 0, 0], box: [0.022, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    index_abduction:
      parent: palm
      origin: {xyz: [0.03, 0.045, 0]}
      limits: {lower: -25, upper: 25, velocity: 300 deg/s, effort: 0.5 Nm}
      inertia: {mass: 2 g, com: [0.0, 0, 0], box: [0.01, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    index_proximal:
      parent: index_abduction
      origin: {rotation: [[0, 0, 1], [1, 0, 0], [0, 1, 0]]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 12 g, com: [0.0225, 0, 0], box: [0.045, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    index_middle:
      parent: index_proximal
      origin: {xyz: [0.045, 0, 0]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 8 g, com: [0.015, 0, 0], box: [0.03, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    index_distal:
      parent: index_middle
      origin: {xyz: [0.03, 0, 0]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 5 g, com: [0.011, 0, 0], box: [0.022, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    thumb_abduction:
      parent: palm
      origin: {xyz: [0.045, -0.01, 0], rotation: [[0, 0, -1], [0, 1, 0], [1, 0, 0]]}
      limits: {lower: -10, upper: 90, velocity: 300 deg/s, effort: 0.6 Nm}
      inertia: {mass: 2 g, com: [0.0, 0, 0], box: [0.01, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    thumb_proximal:
      parent: thumb_abduction
      origin: {rotation: [[0, 0, 1], [1, 0, 0], [0, 1, 0]]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 12 g, com: [0.018, 0, 0], box: [0.036, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    thumb_middle:
      parent: thumb_proximal
      origin: {xyz: [0.036, 0, 0]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 8 g, com: [0.012, 0, 0], box: [0.024, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
    thumb_distal:
      parent: thumb_middle
      origin: {xyz: [0.024, 0, 0]}
      limits: {lower: -5, upper: 95, velocity: 400 deg/s, effort: 0.6 Nm}
      inertia: {mass: 5 g, com: [0.0088, 0, 0], box: [0.0176, 0.016, 0.014]}
      damping: 0.001
      friction: {coulomb: 0.001, viscous: 0.0001}
  frames:
    little_tip: {parent: little_distal, xyz: [0.0176, 0, 0]}
    ring_tip: {parent: ring_distal, xyz: [0.022, 0, 0]}
    middle_tip: {parent: middle_distal, xyz: [0.022, 0, 0]}
    index_tip: {parent: index_distal, xyz: [0.022, 0, 0]}
    thumb_tip: {parent: thumb_distal, xyz: [0.0176, 0, 0]}
clips:
  okay: builtin               # thesis §10.6 OKAY: thumb and index close into a ring (joint keys)
  h_loose: builtin            # H_LOOSE: open to a loose hand (the five fingertips' positions)
poses:
  open: {thumb_abduction: 0 deg, thumb_proximal: 0 deg, thumb_middle: 0 deg, thumb_distal: 0 deg, index_abduction: 0 deg, index_proximal: 0 deg, index_middle: 0 deg, index_distal: 0 deg, middle_abduction: 0 deg, middle_proximal: 0 deg, middle_middle: 0 deg, middle_distal: 0 deg, ring_abduction: 0 deg, ring_proximal: 0 deg, ring_middle: 0 deg, ring_distal: 0 deg, little_abduction: 0 deg, little_proximal: 0 deg, little_middle: 0 deg, little_distal: 0 deg}
  close: {thumb_abduction: 30 deg, thumb_proximal: 80 deg, thumb_middle: 80 deg, thumb_distal: 80 deg, index_abduction: 0 deg, index_proximal: 80 deg, index_middle: 80 deg, index_distal: 80 deg, middle_abduction: 0 deg, middle_proximal: 80 deg, middle_middle: 80 deg, middle_distal: 80 deg, ring_abduction: 0 deg, ring_proximal: 80 deg, ring_middle: 80 deg, ring_distal: 80 deg, little_abduction: 0 deg, little_proximal: 80 deg, little_middle: 80 deg, little_distal: 80 deg}
  point: {thumb_abduction: 30 deg, thumb_proximal: 80 deg, thumb_middle: 80 deg, thumb_distal: 80 deg, index_abduction: 0 deg, index_proximal: 0 deg, index_middle: 0 deg, index_distal: 0 deg, middle_abduction: 0 deg, middle_proximal: 80 deg, middle_middle: 80 deg, middle_distal: 80 deg, ring_abduction: 0 deg, ring_proximal: 80 deg, ring_middle: 80 deg, ring_distal: 80 deg, little_abduction: 0 deg, little_proximal: 80 deg, little_middle: 80 deg, little_distal: 80 deg}
behaviour:
  description: open, close (a grasp) and point with the index finger — both minimum-effort moves (thesis ch. 7, planned off the tick, §10.6 "dynamically consistent") — and the thesis' OKAY and H_LOOSE gestures
  inputs:
    client: [open, close, point, okay, h_loose, {arm_offer: [offer]}]
    peers: [arm]                          # the arm of configs/networks/arm_hands_to_hand.yaml
  outputs: [grasped]                      # to the arm, over the network
  machines:
    hand:
      states: [Open, Closing, Closed, ToPoint, Pointing, ToOkay, Okay, Loosening, Loose, Opening, Taking, Holding]
      final: [Open, Closed, Pointing, Okay, Loose, Holding]
      vars:
        grip: bool                        # the fingers hold a grasp
        ring: bool                        # thumb and index hold the OKAY ring
        part: bool                        # the hand holds the part the arm handed over
      transitions:
        - "Open -> Closing on close: plan.goto(close)"
        - "Closing -> Closed on finished(close): grip := true"
        - "Closing -> Opening on failed(close): motion.play(open)"
        - "Closing -> Opening on fault: motion.play(open)"
        - "Closed -> Opening on open: grip := false, motion.play(open)"
        - "Open -> ToPoint on point: plan.goto(point)"
        - "ToPoint -> Pointing on finished(point)"
        - "ToPoint -> Opening on failed(point): motion.play(open)"
        - "Pointing -> Opening on open: motion.play(open)"
        - "Open -> ToOkay on okay: motion.play(okay)"
        - "ToOkay -> Okay on finished(okay): ring := true"
        - "ToOkay -> Opening on failed(okay): motion.play(open)"
        - "ToOkay -> Opening on fault: motion.play(open)"
        - "Okay -> Opening on open: ring := false, motion.play(open)"
        - "Open -> Loosening on h_loose: motion.play(h_loose)"
        - "Loosening -> Loose on finished(h_loose)"
        - "Loosening -> Opening on failed(h_loose): motion.play(open)"
        - "Loosening -> Opening on fault: motion.play(open)"
        - "Loose -> Opening on open: motion.play(open)"
        - "Opening -> Open on finished(open)"
        - "Opening -> Open on failed(open)"
        # taking a part from the arm (configs/networks/arm_hands_to_hand.yaml): close on it when
        # the arm offers, say grasped once it is held, and say it again to a repeated offer
        # (the network may have lost the first); let go if the arm goes silent meanwhile
        - "Open -> Taking: arm_offer?offer, plan.goto(close)"
        - "Taking -> Taking: arm_offer?offer"
        - "Taking -> Holding on finished(close): part := true, grasped!grasped"
        - "Taking -> Opening on failed(close): motion.play(open)"
        - "Taking -> Opening on fault: motion.play(open)"
        - "Taking -> Opening on lost(arm): motion.play(open)"
        - "Holding -> Holding: arm_offer?offer, grasped!grasped"
        - "Holding -> Opening on open: part := false, motion.play(open)"
  never:
    - "hand.grip and hand != Closed"      # a grasp is released before the hand moves on
    - "hand.ring and hand != Okay"        # the OKAY ring is let go before the hand moves on
    - "hand.part and hand != Holding"     # a part taken from the arm is held until opened
  always_can_reach: "hand == Open"
