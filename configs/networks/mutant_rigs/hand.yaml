# The hand of the mutant hand-off (../arm_hands_to_hand_mutant_deadlock.yaml): it says ready
# only once the arm offered, while the arm offers only once the hand said ready.
name: hand
description: a one-joint hand that waits for the arm's offer before it says ready (a mutant)
loop: {rate: 100 Hz, status_rate: 5 Hz, telemetry_rate: 20 Hz}
buses:
  main: {backend: sim, family: feetech, port: sim, baud: 1000000, latency: 1 ms, timeout: 4 ms}
servos:
  finger: {id: 1, model: STS3215}
joints:
  finger:
    servo: finger
    limits: {min: -90 deg, max: 90 deg, velocity: 180 deg/s, acceleration: 720 deg/s^2, torque: 1 Nm}
    margin: 5 deg
safety:
  temperature: {derate: 60 C, shutdown: 70 C}
  voltage: {derate_below: 6.5 V, shutdown_below: 5.5 V, shutdown_above: 8.6 V}
  derate_floor: 0.3
  stale_after: 25 ms
  reboot: {attempts: 2, window: 10 s, settle: 100 ms}
feedforward: {enabled: false}
shutdown: {park: {finger: 0 deg}, park_duration: 1 s, then: torque_off, timeout: 4 s}
watchdog: {bus_watchdog: 0 ms, port_retry: 500 ms}
behaviour:
  inputs:
    client: [take, release, {arm_offer: [offer]}]
    peers: [arm]
  outputs: [ready]
  machines:
    hand:
      states: [Open, Waiting, Holding]
      final: [Open, Holding]
      transitions:
        - "Open -> Waiting on take"
        - "Waiting -> Holding: arm_offer?offer, ready!ready"   # the mutant: ready only after the offer
        - "Waiting -> Open on lost(arm)"
        - "Holding -> Holding: arm_offer?offer"
        - "Holding -> Open on release"
  always_can_reach: "hand == Open"
