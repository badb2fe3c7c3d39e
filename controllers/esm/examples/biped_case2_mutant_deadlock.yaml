# Mutant of biped case 2 that the checker must reject: the legs do not report their state
# while in support (the `S -> S: m_left!S` self-loop is missing).  After the right leg lands
# the controller waits at L4 for a report that never comes: the controller and the legs are
# deadlocked (only the trunk still answers walk/stop).
behaviour:
  inputs:
    client: [walk, stop]
  machines:
    trunk:
      states: [M, P]
      initial: P
      transitions:
        - "M -> P on stop"            # δ: the trunk tends to stop
        - "P -> M on walk"            # γ: the trunk tends to move
        - "P -> P: m_trunk!P"
        - "M -> M: m_trunk!M"
    leg_left:
      states: [S, T]
      transitions:
        - "S -> T: c_left?lift, motion.play(step_left)"
        - "T -> S on finished(step_left)"
        - "T -> T: m_left!T"
    leg_right:
      like: leg_left
      rename: {c_left: c_right, m_left: m_right, step_left: step_right}
    controller:
      states: [L1, L2, L3, L4, L5, L6, L7, L8]
      vars:
        y_trunk: [M, P]
        y_left: [S, T]
        y_right: [S, T]
      transitions:
        - "L1 -> L2: m_trunk?y_trunk"
        - "L2 -> L1 when y_trunk == P"
        - "L2 -> L3 when y_trunk == M: c_right!lift"
        - "L3 -> L4: m_trunk?y_trunk"
        - "L4 -> L3 when y_trunk == P"
        - "L4 -> L5 when y_trunk == M: m_right?y_right"
        - "L5 -> L3 when y_right == T"
        - "L5 -> L6 when y_right == S: c_left!lift"
        - "L6 -> L7: m_trunk?y_trunk"
        - "L7 -> L6 when y_trunk == P"
        - "L7 -> L8 when y_trunk == M: m_left?y_left"
        - "L8 -> L6 when y_left == T"
        - "L8 -> L3 when y_left == S: c_right!lift"
  never:
    - "leg_left == T and leg_right == T"
  always_can_reach:
    - "leg_left == S and leg_right == S"     # a stop never leaves a leg in the air forever
    - "leg_right == T"                       # ... and the gait can always resume
