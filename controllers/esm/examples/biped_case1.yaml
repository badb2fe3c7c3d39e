# Biped, case 1 (thesis §9.2.3): uninterrupted straight-line walking.
#
# Each leg is in support (S) or transfer (T).  It reports its state on m_* whenever asked
# (the self-loops m!S / m!T), lifts when the controller commands it on c_* (c?lift), and
# touches down when its stepping motion ends: in a real rig β is not spontaneous, it is the
# event the local controller raises when the motion finishes.
#
# The controller (L1..L4) reads the left leg; if it is in support it commands the right leg
# to lift; then it reads the right leg; if in support it commands the left leg to lift.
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
        - "L2 -> L1 when y_left == T"
        - "L2 -> L3 when y_left == S: c_right!lift"
        - "L3 -> L4: m_right?y_right"
        - "L4 -> L3 when y_right == T"
        - "L4 -> L1 when y_right == S: c_left!lift"
  never:
    - "leg_left == T and leg_right == T"    # never both legs in the air
  always_can_reach: "leg_left == S and leg_right == S"
