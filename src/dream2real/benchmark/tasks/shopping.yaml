# Shopping scene (paper Table I): pick-and-place into receptacles, seen top-down, with distractors.
# Success regions are computed from the simulator's scene.json of each repeat's scan (never from
# the method's own models). Parameters are in metres; see docs/BENCHMARK.md for every region type.
scene: shopping
repeats: 7
tasks:
  - name: apple-in-bowl
    instruction: put the apple inside the blue and white bowl
    movable: apple
    success: {type: inside, container: bowl}
  - name: apple-beside-bowl
    instruction: put the apple beside the blue and white bowl
    movable: apple
    # 2-10 cm from the bowl's rim (object centre to the bowl's outer footprint), outside it, on the table
    success: {type: beside, reference: bowl, min_distance: 0.02, max_distance: 0.10}
  - name: orange-in-bowl
    instruction: put the orange inside the blue and white bowl
    movable: orange
    success: {type: inside, container: bowl}
  - name: cookies-in-box
    instruction: put the cookies inside the square metal box
    movable: cookies
    success: {type: inside, container: metal box}
  - name: banana-in-basket
    instruction: put the banana inside the wicker basket
    movable: banana
    success: {type: inside, container: basket}
