# Shelf scene (paper Table II, 6-DoF): the bottle lying on the table must end up upright
# (within 20 degrees, cap up), resting on a level of the shelf, and satisfy the named relation.
# "front" is towards the robot, which stands at -x.
scene: shelf
repeats: 10
tasks:
  - name: shelf-row
    instruction: stand the lying bottle upright to make a row with the other bottles
    movable: lying bottle
    success: {type: upright_on, support: shelf, relation: row, reference_tag: row}
  - name: shelf-front-of-book
    instruction: stand the bottle upright in front of the book
    movable: lying bottle
    success: {type: upright_on, support: shelf, relation: in_front_of, reference: book}
  - name: shelf-near-plant
    instruction: stand the bottle upright near the plant
    movable: lying bottle
    success: {type: upright_on, support: shelf, relation: near, reference: plant}
