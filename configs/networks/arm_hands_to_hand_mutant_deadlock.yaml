# A mutant of arm_hands_to_hand: the arm waits for the hand's ready before it offers, the hand
# waits for the arm's offer before it says ready.  Each rig checks clean alone (the other's
# message may come at any time); the network deadlocks — only losing a peer would end the
# wait — and the checker says so with the shortest counterexample:
#   motiond check arm_hands_to_hand_mutant_deadlock     (exit 1)
network:
  name: arm-hands-to-hand-mutant-deadlock
  description: both sides of the hand-off wait for the other first
  rigs:
    arm: {config: mutant_rigs/arm.yaml}
    hand: {config: mutant_rigs/hand.yaml}
  links:
    - {from: arm.offer, to: hand.arm_offer, capacity: 1}
    - {from: hand.ready, to: arm.hand_ready, capacity: 1}
