# A pick cycle written with a composite state: Working contains the machine Approach -> Grasp
# -> Lift, each step the end of a motion.  A stop, a driver fault, or the cycle's time budget
# leaves Working from wherever it is (one transition each, written once on the parent), stops
# the motion and sends the arm home.  The checker sees the flattened machine (Working.Approach,
# Working.Grasp, Working.Lift); the diagrams draw Working as a box around its machine.
behaviour:
  rate: 50 Hz
  params:
    cycle: 10 s                                 # the longest a pick may take
  inputs:
    client: [pick, stop]
  machines:
    arm:
      states: [Idle, Working, Homing]
      composite:
        Working:                                # entered at Approach
          states: [Approach, Grasp, Lift]
          transitions:
            - "Approach -> Grasp on finished(approach): motion.play(grasp)"
            - "Grasp -> Lift on finished(grasp): motion.play(lift)"
      transitions:
        - "Idle -> Working on pick: motion.play(approach)"
        - "Working.Lift -> Idle on finished(lift): client.notify(picked)"
        - "Working -> Homing on stop: motion.stop(), pose.goto(home)"
        - "Working -> Homing on fault: motion.stop(), pose.goto(home)"
        - "Working -> Homing after(cycle): motion.stop(), pose.goto(home), client.notify(timeout)"
        - "Working.Approach -> Homing on failed(approach): pose.goto(home)"
        - "Working.Grasp -> Homing on failed(grasp): pose.goto(home)"
        - "Working.Lift -> Homing on failed(lift): pose.goto(home)"
        - "Homing -> Idle on finished(home)"
        - "Homing -> Idle on failed(home): client.notify(home_failed)"
  always_can_reach: "arm == Idle"
  whenever:                                     # the cycle's budget bounds every pick
    - "arm == Working.Approach then arm in {Idle, Homing} within cycle"
