# TRILHA (thesis ch. 8 and §10.2; the 1995 program TRILHA.C with OBSTAC.OUT and TRILHA.OUT):
# a planar region decomposed into a grid, obstacles and the region's border held at a high
# potential, the goal at 0, the free cells relaxed by the discrete Laplace equation (8.1),
# and the best path between two points under the cost alpha*P + beta*D (8.2).  The thesis'
# figures 8.1 and 10.6-10.7 are not in the source text; this is a region of the same kind: a
# 1 m x 1 m floor with two staggered walls, a pillar between them given a higher potential
# (the thesis: "a higher potential keeps the actor further away") and a crate turned 30
# degrees.  A body 50 mm long moves along the path with its long axis along it (ch. 8).
scene: trilha
plane: 0 m                        # the region is the plane z = 0
bounds: {lower: [0, 0], upper: [1.0, 1.0]}
resolution: 10 mm                 # 101 x 101 cells
alpha: 1                          # the potential's weight
beta: 1                           # the length's weight
body_radius: 25 mm                # half the moving body's length
start: [0.1, 0.1]
goal: [0.9, 0.9]
max_speed: 0.25 m/s              # the body's largest speed
max_acceleration: 0.5             # [m/s^2] its largest acceleration
obstacles:
  - {name: wall_a, type: box, centre: [0.30, 0.325, 0], size: [0.04, 0.65, 0.2], clearance: 15 mm}
  - {name: wall_b, type: box, centre: [0.70, 0.675, 0], size: [0.04, 0.65, 0.2], clearance: 15 mm}
  - {name: pillar, type: sphere, centre: [0.50, 0.50, 0], radius: 40 mm, clearance: 15 mm,
     potential: 2}
  - {name: crate, type: box, centre: [0.15, 0.88, 0], size: [0.08, 0.08, 0.2], yaw: 30 deg,
     clearance: 15 mm}
