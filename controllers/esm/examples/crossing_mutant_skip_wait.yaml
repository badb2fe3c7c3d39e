# Mutant of the street crossing that the checker must reject: the controller turns light 1
# green without waiting for light 2 to go through yellow and red.  Both lights are green.
behaviour:
  rate: 20 Hz
  machines:
    controller:
      states: [L1, L2, L3, L4]
      transitions:
        - "L1 -> L2 after 1s: n1!yr, n2!rg"     # dt_y
        - "L2 -> L3 after 3s: n1!rg"            # MUTANT: light 1 green before light 2 went yellow
        - "L3 -> L4 after 1s: n2!gy"
        - "L4 -> L1 after 3s: n2!yr, n1!gy"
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
