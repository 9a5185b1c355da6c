# Shopping scene (paper Fig. 1/Table I): fruit and groceries, three receptacles, distractors.
# Seen top-down; positions are (x, y) on the table (z = 0); the robot stands at x = -0.5.
name: shopping
description: Groceries on a table with a bowl, a metal box and a wicker basket, plus distractors (top-down).
workspace: [-0.22, -0.28, 0.26, 0.28]
scan:
  center: [0.02, 0.0, 0.03]
  radius: 0.6
  first_view: top
  elevations_deg: [70, 55, 42]
  azimuth_center_deg: 180
  azimuth_span_deg: 150
objects:
  - name: apple
    description: a red apple
    shape: {type: apple, radius: 0.035}
    position: [-0.05, -0.02]
    tags: [fruit, movable]
  - name: orange
    description: an orange
    shape: {type: orange, radius: 0.034}
    position: [0.035, 0.0]
    tags: [fruit, movable]
  - name: banana
    description: a yellow banana
    shape: {type: banana, length: 0.17, radius: 0.017}
    position: [-0.14, -0.15]
    orientation: [0, 0, 10]
    shuffle: pose
    tags: [fruit, movable]
  - name: cookies
    description: a box of cookies
    shape: {type: cookie_box, extents: [0.1, 0.07, 0.035]}
    position: [0.0, -0.17]
    shuffle: pose
    tags: [movable]
  - name: bowl
    description: a blue and white bowl
    shape: {type: bowl, radius: 0.08, height: 0.055}
    position: [0.12, 0.12]
    fixed: true
    tags: [receptacle]
  - name: metal box
    description: a square metal box
    shape: {type: metal_box, extents: [0.13, 0.13, 0.055]}
    position: [0.145, -0.14]
    fixed: true
    tags: [receptacle]
  - name: basket
    description: a wicker basket
    shape: {type: basket, extents: [0.2, 0.14, 0.07]}
    position: [-0.12, 0.2]
    fixed: true
    tags: [receptacle]
  - name: mug
    description: a teal mug
    shape: {type: mug, radius: 0.035, height: 0.08, color: [0.1, 0.55, 0.55]}
    position: [0.2, 0.0]
    orientation: [0, 0, 90]
    shuffle: pose
    tags: [distractor]
  - name: duck
    description: a yellow rubber duck
    shape: {type: duck, size: 0.07}
    position: [-0.18, 0.03]
    orientation: [0, 0, -30]
    shuffle: pose
    tags: [distractor]
  - name: can
    description: a red soda can
    shape: {type: can, radius: 0.03, height: 0.1}
    position: [0.02, 0.22]
    tags: [distractor]
  - name: block
    description: a blue toy brick
    shape: {type: block, extents: [0.064, 0.032, 0.02], color: [0.15, 0.35, 0.85]}
    position: [-0.08, 0.075]
    orientation: [0, 0, 20]
    shuffle: pose
    tags: [distractor]
