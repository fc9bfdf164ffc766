# Class groups of the segmenter (COCO names). Only a prior: whether an object
# moves is decided from geometry (docs/architecture.md 5).
prior_dynamic: [person, bird, cat, dog, horse, sheep, cow, elephant, bear, zebra, giraffe]
movable: [chair, bottle, cup, book, laptop, backpack, umbrella, handbag, suitcase, sports ball, wine glass,
          bowl, mouse, remote, keyboard, cell phone, teddy bear, potted plant, vase, scissors, bicycle]
