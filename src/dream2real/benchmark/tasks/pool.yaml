# Pool scenes (paper Table I): complete a lattice pattern of balls with the black ball.
# The gap is found by fitting the pattern's template to the remaining pattern balls
# (tagged in the scene file) of each shuffled scan: the pattern moves rigidly between repeats.
repeats: 5
tasks:
  - name: pool-triangle
    scene: pool
    instruction: complete the triangle with the black ball
    movable: black ball
    # hollow triangle outline of side 5 (12 balls), spacing 0.045 m
    success: {type: pattern_gap, tag: triangle, template: {kind: triangle_outline, side: 5, spacing: 0.045},
              tolerance: 0.015}
  - name: pool-x
    scene: pool-x
    instruction: complete the X shape with the black ball
    movable: black ball
    # two diagonals of 5 sharing their centre (9 balls), spacing 0.042 m in x and in y
    success: {type: pattern_gap, tag: x_shape, template: {kind: x, arm: 5, spacing: 0.042}, tolerance: 0.015}
