# The arm hands a part to the hand (docs/networks.md "Writing a handshake that survives loss"):
# on the client's hand_over the arm offers the part; the hand closes on it and says grasped;
# the arm lets go by going home.  The network may lose any message, so the arm repeats its
# offer every 0.5 s until it hears grasped, and the hand answers a repeated offer with
# grasped again (it is idempotent); either side that loses the other holds on to the part
# (the arm stops offering; a hand still closing opens again).
# Check it as one network:  motiond check arm_hands_to_hand
network:
  name: arm-hands-to-hand
  description: a hand-off handshake between the arm and the hand, robust to lost messages
  peer_lost: 0.5 s
  rigs:
    arm: {config: ../arm.yaml, zenoh: tcp/127.0.0.1:7447}     # where each daemon listens
    hand: {config: ../hand.yaml, base: {xyz: [0.25, 0.0, 0.10], rpy: [0, 0, 180 deg]},
           zenoh: tcp/127.0.0.1:7449}
  links:
    - {from: arm.offer, to: hand.arm_offer, capacity: 1}        # "take it" (repeated)
    - {from: hand.grasped, to: arm.hand_grasped, capacity: 1}   # "I hold it" (repeated)
  always_can_reach:
    - "arm.arm == Home and hand.hand == Open"   # however the hand-off went, both can go back
  check: {max_seconds: 120}   # ~18 000 states: 4-10 s of CPU, longer on a loaded host
