# Pool scene, X layout (generated lattice; the gap is at [0.154, 0.084]).
name: pool-x
description: 'Pool balls on a green table: eight form an X of nine with one gap (complete it with the black ball).'
workspace: [-0.19, -0.24, 0.25, 0.24]
scan:
  center: [0.03, 0.0, 0.02]
  radius: 0.6
  first_view: top
  elevations_deg: [70, 55, 42]
  azimuth_center_deg: 180
  azimuth_span_deg: 150
objects:
- name: pool table
  description: a green pool table
  shape:
    type: felt
    extents: [0.5, 0.56]
    thickness: 0.01
  position: [0.03, 0.0, 0.011]
  fixed: true
  shuffle: none
  tags: [support]
- name: yellow ball
  description: a yellow ball
  shape:
    type: ball
    radius: 0.02
    color: [0.95, 0.8, 0.1]
  position: [-0.014, -0.084]
  support_z: 0.01
  group: pattern
  tags: [x_shape]
- name: blue ball
  description: a blue ball
  shape:
    type: ball
    radius: 0.02
    color: [0.1, 0.2, 0.8]
  position: [0.028, -0.042]
  support_z: 0.01
  group: pattern
  tags: [x_shape]
- name: red ball
  description: a red ball
  shape:
    type: ball
    radius: 0.02
    color: [0.85, 0.1, 0.1]
  position: [0.07, 0.0]
  support_z: 0.01
  group: pattern
  tags: [x_shape]
- name: purple ball
  description: a purple ball
  shape:
    type: ball
    radius: 0.02
    color: [0.45, 0.15, 0.6]
  position: [0.112, 0.042]
  support_z: 0.01
  group: pattern
  tags: [x_shape]
- name: orange ball
  description: a orange ball
  shape:
    type: ball
    radius: 0.02
    color: [1.0, 0.5, 0.05]
  position: [-0.014, 0.084]
  support_z: 0.01
  group: pattern
  tags: [x_shape]
- name: maroon ball
  description: a maroon ball
  shape:
    type: ball
    radius: 0.02
    color: [0.5, 0.08, 0.1]
  position: [0.028, 0.042]
  support_z: 0.01
  group: pattern
  tags: [x_shape]
- name: white ball
  description: a white ball
  shape:
    type: ball
    radius: 0.02
    color: [0.95, 0.95, 0.92]
  position: [0.112, -0.042]
  support_z: 0.01
  group: pattern
  tags: [x_shape]
- name: pink ball
  description: a pink ball
  shape:
    type: ball
    radius: 0.02
    color: [0.95, 0.5, 0.7]
  position: [0.154, -0.084]
  support_z: 0.01
  group: pattern
  tags: [x_shape]
- name: yellow striped ball
  description: a yellow and white striped ball
  shape:
    type: ball
    radius: 0.02
    color: [0.95, 0.8, 0.1]
    stripe: true
  position: [-0.12, 0.17]
  support_z: 0.01
  tags: [loose]
  orientation: [90, 0, 0]
- name: blue striped ball
  description: a blue and white striped ball
  shape:
    type: ball
    radius: 0.02
    color: [0.1, 0.2, 0.8]
    stripe: true
  position: [-0.1, -0.18]
  support_z: 0.01
  tags: [loose]
  orientation: [90, 0, 0]
- name: red striped ball
  description: a red and white striped ball
  shape:
    type: ball
    radius: 0.02
    color: [0.85, 0.1, 0.1]
    stripe: true
  position: [0.2, 0.19]
  support_z: 0.01
  tags: [loose]
  orientation: [90, 0, 0]
- name: purple striped ball
  description: a purple and white striped ball
  shape:
    type: ball
    radius: 0.02
    color: [0.45, 0.15, 0.6]
    stripe: true
  position: [0.21, -0.19]
  support_z: 0.01
  tags: [loose]
  orientation: [90, 0, 0]
- name: orange striped ball
  description: a orange and white striped ball
  shape:
    type: ball
    radius: 0.02
    color: [1.0, 0.5, 0.05]
    stripe: true
  position: [-0.05, 0.2]
  support_z: 0.01
  tags: [loose]
  orientation: [90, 0, 0]
- name: maroon striped ball
  description: a maroon and white striped ball
  shape:
    type: ball
    radius: 0.02
    color: [0.5, 0.08, 0.1]
    stripe: true
  position: [-0.06, -0.2]
  support_z: 0.01
  tags: [loose]
  orientation: [90, 0, 0]
- name: white striped ball
  description: a white and white striped ball
  shape:
    type: ball
    radius: 0.02
    color: [0.95, 0.95, 0.92]
    stripe: true
  position: [-0.15, -0.08]
  support_z: 0.01
  tags: [loose]
  orientation: [90, 0, 0]
- name: black ball
  description: a black ball
  shape:
    type: ball
    radius: 0.02
    color: [0.04, 0.04, 0.04]
  position: [-0.13, 0.05]
  support_z: 0.01
  tags: [movable]
