# The Motoman L-3 geometry of the thesis (§10.3): five revolute joints (waist, shoulder, elbow,
# wrist pitch, wrist roll) plus a gripper, on Feetech STS3215 servos like an SO-101 arm.
# No hardware: motiond --config arm --sim
name: arm
description: 5-DOF Motoman L-3 geometry + gripper on 6 STS3215 (SO-101 style)
loop:
  rate: 200 Hz
  status_rate: 5 Hz
  telemetry_rate: 50 Hz
buses:
  main:
    backend: feetech
    port: /dev/ttyACM0
    baud: 1000000
    latency: 1 ms
    timeout: 4 ms
servos:
  waist: {id: 1, model: STS3215}
  shoulder: {id: 2, model: STS3215}
  elbow: {id: 3, model: STS3215}
  wrist_pitch: {id: 4, model: STS3215}
  wrist_roll: {id: 5, model: STS3215}
  gripper: {id: 6, model: STS3215}
joints:
  waist:
    servo: waist
    limits: {min: -160 deg, max: 160 deg, velocity: 180 deg/s, acceleration: 720 deg/s^2, torque: 1.5 Nm}
    margin: 5 deg
  shoulder:
    servo: shoulder
    limits: {min: -100 deg, max: 100 deg, velocity: 150 deg/s, acceleration: 600 deg/s^2, torque: 1.5 Nm}
    margin: 5 deg
  elbow:
    servo: elbow
    direction: -1
    limits: {min: -100 deg, max: 100 deg, velocity: 150 deg/s, acceleration: 600 deg/s^2, torque: 1.5 Nm}
    margin: 5 deg
  wrist_pitch:
    servo: wrist_pitch
    limits: {min: -100 deg, max: 100 deg, velocity: 240 deg/s, acceleration: 1200 deg/s^2, torque: 1.5 Nm}
    margin: 5 deg
  wrist_roll:
    servo: wrist_roll
    limits: {min: -170 deg, max: 170 deg, velocity: 260 deg/s, acceleration: 1500 deg/s^2, torque: 1.0 Nm}
    margin: 5 deg
  gripper:
    servo: gripper
    limits: {min: -10 deg, max: 100 deg, velocity: 200 deg/s, acceleration: 1000 deg/s^2, torque: 0.8 Nm}
    margin: 2 deg
safety:
  temperature: {derate: 60 C, shutdown: 70 C}
  voltage: {derate_below: 6.5 V, shutdown_below: 5.5 V, shutdown_above: 8.6 V}
  derate_floor: 0.3
  stale_after: 25 ms
  reboot: {attempts: 2, window: 10 s, settle: 100 ms}
# Inverse-dynamics feedforward (gravity, inertia, payload from kinematics:) as goal offsets
# τ/K on the position-mode STS3215s; K per joint is derived from the servo's P coefficient
# (or set joints.<name>.stiffness [N·m/rad] after calibrating; docs/configuration.md).
feedforward: {enabled: true, max_offset: 10 deg, ramp: 500 ms}
shutdown:
  park: {waist: 0 deg, shoulder: -80 deg, elbow: 80 deg, wrist_pitch: 40 deg, wrist_roll: 0 deg}
  park_duration: 2.5 s
  then: torque_off
  timeout: 5 s
watchdog:
  bus_watchdog: 0 ms   # STS3215 has no bus watchdog: a killed daemon leaves the last goal held
  port_retry: 500 ms
api:
  # socket: default $XDG_RUNTIME_DIR/motiond/<name>.sock, else /run/motiond/<name>.sock
  host: null     # 127.0.0.1 to also listen on TCP (another address needs a token)
  port: null
kinematics:                   # Motoman L-3 geometry, modified DH (thesis §10.3, docs/local-control.md)
  angle_unit: deg
  gravity: [0, 0, -9.81]
  joints:
    waist:
      modified_dh: {a: 0, alpha: 0, d: 0.05, theta: 0}
      limits: {lower: -160, upper: 160, velocity: 180 deg/s, effort: 1.5 Nm}
      inertia: {mass: 200 g, box: [0.04, 0.04, 0.04]}
      friction: {coulomb: 0.01, viscous: 0.005}
    shoulder:
      parent: waist
      modified_dh: {a: 0, alpha: -90, d: 0, theta: 0}
      limits: {lower: -100, upper: 100, velocity: 150 deg/s, effort: 1.5 Nm}
      inertia: {mass: 150 g, com: [0.06, 0, 0], box: [0.12, 0.03, 0.03]}
      friction: {coulomb: 0.01, viscous: 0.005}
    elbow:
      parent: shoulder
      modified_dh: {a: 0.12, alpha: 0, d: 0, theta: 0}
      limits: {lower: -100, upper: 100, velocity: 150 deg/s, effort: 1.5 Nm}
      inertia: {mass: 100 g, com: [0.05, 0, 0], box: [0.10, 0.025, 0.025]}
      friction: {coulomb: 0.01, viscous: 0.005}
    wrist_pitch:
      parent: elbow
      modified_dh: {a: 0.10, alpha: 0, d: 0, theta: 0}
      limits: {lower: -100, upper: 100, velocity: 240 deg/s, effort: 1.5 Nm}
      inertia: {mass: 50 g, com: [0.01, 0, 0], box: [0.03, 0.03, 0.03]}
      friction: {coulomb: 0.01, viscous: 0.005}
    wrist_roll:
      parent: wrist_pitch
      modified_dh: {a: 0, alpha: 90, d: 0, theta: 0}
      limits: {lower: -170, upper: 170, velocity: 260 deg/s, effort: 1 Nm}
      inertia: {mass: 40 g, com: [0, 0, 0.01], box: [0.02, 0.02, 0.03]}
      friction: {coulomb: 0.01, viscous: 0.005}
    gripper:
      parent: wrist_roll
      origin: {xyz: [0, 0, 0.03]}
      limits: {lower: -10, upper: 100, velocity: 200 deg/s, effort: 0.8 Nm}
      inertia: {mass: 30 g, box: [0.02, 0.04, 0.02]}
  frames:
    tool: {parent: wrist_roll, xyz: [0, 0, 0.06]}   # between the gripper's fingers
clips:                        # the L-3's programs: Cartesian paths of the tool
  line: builtin               # a 100 mm straight line across its front
  circle: builtin             # a 20 mm circle on a board leaning back in front of it
  pick: builtin               # pick-and-place with approach and retreat, using the gripper
poses:
  home: {waist: 0 deg, shoulder: -80 deg, elbow: 80 deg, wrist_pitch: 40 deg, wrist_roll: 0 deg}
  ready: {waist: 0 deg, shoulder: -20 deg, elbow: 60 deg, wrist_pitch: -30 deg, wrist_roll: 0 deg}
targets:
  target: [0.203, 0.063, 0.076]  # [m] the Cartesian pose of 'reach' (ik.track(tool, target))
# What the path planner keeps clear of (motionctl plan, docs/planning.md): the desk the arm
# stands on (its base at z = 0) and a 5 x 5 x 6 cm block on it, off to the arm's right.
# From home, `motionctl plan tool 0.1 -0.2 0.05` goes over the block to the desk beyond it.
obstacles:
  - {name: desk, type: plane, normal: [0, 0, 1], height: 0 m, clearance: 10 mm}
  - {name: block, type: box, centre: [0.16, -0.11, 0.03], size: [0.05, 0.05, 0.06],
     clearance: 10 mm}
behaviour:
  description: home, ready, go to a Cartesian pose (IK of the tool), draw a line or a circle, pick and place, back home
  inputs:
    client: [home, ready, reach, line, circle, pick, stop, hand_over, {hand_grasped: [grasped]}]
    peers: [hand]                         # the hand of configs/networks/arm_hands_to_hand.yaml
  outputs: [reaching, offer]              # to other rigs of a network (configs/networks/)
  machines:
    arm:
      states: [Home, ToReady, Ready, Reaching, Drawing, Picking, ToHome, Offering, Releasing]
      final: [Home, Ready]
      vars:
        tracking: bool                    # IK is steering the tool
        program: bool                     # a program (line, circle, pick) is running
      transitions:
        - "Home -> ToReady on ready: motion.play(ready)"
        - "ToReady -> Ready on finished(ready)"
        - "ToReady -> Home on failed(ready)"
        - "ToReady -> Ready on stop: motion.stop()"
        - "Ready -> Reaching on reach: tracking := true, ik.track(tool, target), reaching!start"
        - "Reaching -> Ready on stop: tracking := false, ik.stop(tool), reaching!stop"
        - "Reaching -> Ready on failed(tool): tracking := false, ik.stop(tool), reaching!stop"   # out of reach
        - "Reaching -> Ready on fault: tracking := false, ik.stop(tool), reaching!stop"
        - "Reaching -> Reaching after 0.5 s: reaching!start"   # again: a network may lose a message
        - "Ready -> Drawing on line: program := true, motion.play(line)"
        - "Ready -> Drawing on circle: program := true, motion.play(circle)"
        - "Drawing -> Ready on finished(line): program := false"
        - "Drawing -> Ready on finished(circle): program := false"
        - "Drawing -> Ready on failed(line): program := false"
        - "Drawing -> Ready on failed(circle): program := false"
        - "Ready -> Picking on pick: program := true, motion.play(pick)"
        - "Picking -> Ready on finished(pick): program := false"
        - "Picking -> Ready on failed(pick): program := false"
        - "Drawing -> Ready on stop: program := false, motion.stop()"
        - "Picking -> Ready on stop: program := false, motion.stop()"
        - "Drawing -> Ready on fault: program := false, motion.stop()"
        - "Picking -> Ready on fault: program := false, motion.stop()"
        - "Ready -> ToHome on home: motion.play(home)"
        - "ToHome -> Home on finished(home)"
        - "ToHome -> Ready on failed(home)"
        - "ToHome -> Ready on stop: motion.stop()"
        # handing the part over to the hand (configs/networks/arm_hands_to_hand.yaml): offer it
        # until the hand says it holds it, then let go by going home; a network may lose any
        # message, so the offer is repeated every 0.5 s and a repeated grasped is taken again
        - "Ready -> Offering on hand_over: offer!offer"
        - "Offering -> Offering after 0.5 s: offer!offer"
        - "Offering -> Releasing: hand_grasped?grasped, motion.play(home)"
        - "Offering -> Ready on stop"
        - "Offering -> Ready on lost(hand)"   # the hand went silent: keep the part
        - "Releasing -> Releasing: hand_grasped?grasped"
        - "Releasing -> Home on finished(home)"
        - "Releasing -> Ready on failed(home)"
        - "Releasing -> Ready on stop: motion.stop()"
  never:
    - "arm.tracking and arm != Reaching"   # IK never keeps steering once the arm left Reaching
    - "arm.program and arm != Drawing and arm != Picking"   # a program ends before the arm moves on
    - "arm.tracking and arm.program"       # never IK tracking while a program plays
  always_can_reach: "arm == Home"
