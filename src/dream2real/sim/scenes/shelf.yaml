# Shelf scene (6-DoF): a two-level shelf with upright bottles in a row, a book and a potted
# plant; one bottle lies on its side on the table in front. The robot stands at x = -0.5.
name: shelf
description: A two-level wooden shelf with bottles in a row, a book and a plant; one bottle lies on the table.
workspace: [-0.2, -0.26, 0.06, 0.26]
scan:
  center: [0.08, 0.0, 0.12]
  radius: 0.55
  first_view: front
  first_elevation_deg: 22
  elevations_deg: [12, 32, 50]
  azimuth_center_deg: 180
  azimuth_span_deg: 110
objects:
  - name: shelf
    description: a wooden shelf
    shape: {type: shelf, depth: 0.2, width: 0.6, height: 0.4, levels: [0.0, 0.2], board: 0.02}
    position: [0.2, 0.0]
    fixed: true
    shuffle: none
    tags: [furniture]
  - name: bottle 1
    description: a green bottle
    shape: {type: bottle, radius: 0.028, height: 0.15, color: [0.1, 0.45, 0.2]}
    position: [0.19, -0.22]
    support_z: 0.02
    group: row
    shuffle: none
    tags: [bottle, row]
  - name: bottle 2
    description: a green bottle
    shape: {type: bottle, radius: 0.028, height: 0.15, color: [0.1, 0.45, 0.2]}
    position: [0.19, -0.15]
    support_z: 0.02
    group: row
    shuffle: none
    tags: [bottle, row]
  - name: bottle 3
    description: a green bottle
    shape: {type: bottle, radius: 0.028, height: 0.15, color: [0.1, 0.45, 0.2]}
    position: [0.19, -0.08]
    support_z: 0.02
    group: row
    shuffle: none
    tags: [bottle, row]
  - name: book
    description: a red book
    shape: {type: book, extents: [0.03, 0.12, 0.17], color: [0.7, 0.1, 0.1]}
    position: [0.23, 0.12]
    orientation: [0, 0, -90]
    support_z: 0.02
    shuffle: none
    tags: [book]
  - name: plant
    description: a potted plant
    shape: {type: plant, pot_radius: 0.04, pot_height: 0.06, leaf_length: 0.07}
    position: [0.2, 0.14]
    support_z: 0.22
    shuffle: none
    tags: [plant]
  - name: lying bottle
    description: a green bottle lying on its side
    shape: {type: bottle, radius: 0.028, height: 0.15, color: [0.1, 0.45, 0.2]}
    position: [-0.1, 0.08]
    orientation: [90, 0, 0]
    shuffle: pose
    tags: [bottle, movable]
