# Biped, case 2 (thesis §9.2.4): walking that stops when the trunk stops and resumes after.
#
# The trunk is moving (M) or stopped (P); a client's `walk` / `stop` (the thesis' γ / δ)
# switch it, and it reports its state on m_trunk.  The 8-state controller reads the trunk
# before every command to a leg.
#
# Corrected from the thesis (see docs/global-control.md, "What the checker found"): in the
# thesis, a stop seen at L4 or L7 sends the controller back to L1, which on resuming commands
# the right leg without reading the left one; if the left leg was lifted just before the stop,
# both legs end up in the air (biped_case2_thesis.yaml is the verbatim model, and
# `motiond check` prints that counterexample).  Here a stop keeps the controller in its
# current phase (L4 -> L3, L7 -> L6) until the trunk moves again, and the leg reads are guarded
# by `y_trunk == M`, so the choice no longer depends on firing order.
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
        - "S -> S: m_left!S"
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
  whenever:
    # walking with both feet down, a leg lifts in the same tick (the controller never dawdles);
    # "a lift is followed by a put-down within 2 s" cannot be proved: it depends on the step's
    # motion ending, which the checker does not assume (docs/global-control.md §8)
    - "trunk == M and leg_left == S and leg_right == S then leg_left == T or leg_right == T within 0 ticks"
