# The arm of the mutant hand-off (../arm_hands_to_hand_mutant_deadlock.yaml): it waits for the
# hand to say ready before it offers, while the hand waits for the offer before it says
# ready.  Each side checks clean alone; together they deadlock.
name: arm
description: a one-joint arm whose hand-off waits for the hand first (a mutant)
loop: {rate: 100 Hz, status_rate: 5 Hz, telemetry_rate: 20 Hz}
buses:
  main: {backend: sim, family: feetech, port: sim, baud: 1000000, latency: 1 ms, timeout: 4 ms}
servos:
  gripper: {id: 1, model: STS3215}
joints:
  gripper:
    servo: gripper
    limits: {min: -90 deg, max: 90 deg, velocity: 180 deg/s, acceleration: 720 deg/s^2, torque: 1 Nm}
    margin: 5 deg
safety:
  temperature: {derate: 60 C, shutdown: 70 C}
  voltage: {derate_below: 6.5 V, shutdown_below: 5.5 V, shutdown_above: 8.6 V}
  derate_floor: 0.3
  stale_after: 25 ms
  reboot: {attempts: 2, window: 10 s, settle: 100 ms}
feedforward: {enabled: false}
shutdown: {park: {gripper: 0 deg}, park_duration: 1 s, then: torque_off, timeout: 4 s}
watchdog: {bus_watchdog: 0 ms, port_retry: 500 ms}
behaviour:
  inputs:
    client: [hand_over, done, {hand_ready: [ready]}]
    peers: [hand]
  outputs: [offer]
  machines:
    arm:
      states: [Ready, Waiting, Offering]
      final: [Ready]
      transitions:
        - "Ready -> Waiting on hand_over"                      # the mutant: wait for ready first
        - "Waiting -> Offering: hand_ready?ready, offer!offer"
        - "Waiting -> Ready on lost(hand)"
        - "Offering -> Offering after 0.5 s: offer!offer"
        - "Offering -> Ready on done"
        - "Offering -> Ready on lost(hand)"
        - "Ready -> Ready: hand_ready?ready"
        - "Offering -> Offering: hand_ready?ready"
  always_can_reach: "arm == Ready"
