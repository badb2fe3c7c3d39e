# Street crossing (thesis §10.1.2): two traffic lights, a timer-driven controller, two cars.
#
# Each light (G/Y/R) changes only when the controller commands it on n* (gy, yr, rg) and
# reports its colour on m* to the car of its street.  The controller L1..L4 is driven by two
# timers, dt_y (yellow) < dt_g (green); a light stays red for dt_y + dt_g.  A car moves on green
# and stops on yellow or red.  Light 1 starts yellow and light 2 red, so the controller's
# first step (after dt_y) turns light 1 red and light 2 green.
#
# The timing is two parameters, dt_y = yellow and dt_g = green, and the thesis' constraint
# dt_y < dt_g is an assumption checked at load: a rig that overrides them (behaviour: {file:
# crossing.yaml, params: {green: 20 s}}) and breaks it is refused.  Typo fixed: the
# controller's last action returns to L1.
behaviour:
  rate: 20 Hz
  params:
    yellow: 1 s                                 # dt_y
    green: 3 s                                  # dt_g
  assume:
    - "yellow < green"                          # the thesis: dt_y < dt_g
  machines:
    controller:
      states: [L1, L2, L3, L4]
      transitions:
        - "L1 -> L2 after(yellow): n1!yr, n2!rg"
        - "L2 -> L3 after(green): n2!gy"
        - "L3 -> L4 after(yellow): n2!yr, n1!rg"
        - "L4 -> L1 after(green): n1!gy"
    light1:
      states: [G, Y, R]
      initial: Y
      transitions:
        - "G -> G: m1!G"
        - "Y -> Y: m1!Y"
        - "R -> R: m1!R"
        - "G -> Y: n1?gy"
        - "Y -> R: n1?yr"
        - "R -> G: n1?rg"
    light2:
      like: light1
      rename: {m1: m2, n1: n2}
      initial: R
    car1:
      states: [S, M]
      transitions:
        - "S -> M: m1?G"
        - "M -> S: m1?Y"
        - "M -> S: m1?R"
    car2:
      like: car1
      rename: {m1: m2}
  never:
    - "light1 == G and light2 == G"
    - "car1 == M and light1 == R"     # a car never moves on red
    - "car2 == M and light2 == R"
  whenever:                           # timed properties, checked in engine mode
    - "light1 == R then light1 == G exactly yellow + green"   # red lasts dt_y + dt_g
    - "light2 == R then light2 == G exactly yellow + green"
    - "light1 == G then car1 == M within 1 tick"              # a car starts on green
