# Mutant of biped case 1 that the checker must reject: at L2 the controller commands the right
# leg to lift without waiting for the left leg to be in support (the two L2 transitions of
# case 1 became one unguarded transition).  Both legs can be in the air.
behaviour:
  machines:
    leg_left:
      states: [S, T]
      transitions:
        - "S -> T: c_left?lift, motion.play(step_left)"   # α: lift on command
        - "T -> S on finished(step_left)"                 # β: touch-down ends the step
        - "S -> S: m_left!S"                              # report: m!x
        - "T -> T: m_left!T"
    leg_right:
      like: leg_left
      rename: {c_left: c_right, m_left: m_right, step_left: step_right}
    controller:
      states: [L1, L2, L3, L4]
      vars:
        y_left: [S, T]
        y_right: [S, T]
      transitions:
        - "L1 -> L2: m_left?y_left"
        - "L2 -> L3: c_right!lift"      # MUTANT: reads the left leg but does not wait for S
        - "L3 -> L4: m_right?y_right"
        - "L4 -> L3 when y_right == T"
        - "L4 -> L1 when y_right == S: c_left!lift"
  never:
    - "leg_left == T and leg_right == T"    # never both legs in the air
  always_can_reach: "leg_left == S and leg_right == S"
