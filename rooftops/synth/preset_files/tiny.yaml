# Tiny dataset for fast tests: one gable house, 20 images (4 exposures) at 640x480,
# GSD 7.5 cm (the default rig's ground footprint); low overlaps spread the four
# exposures so that the obliques see the house.
archetypes: [gable]
synth:
  scene:
    trees: 2
    cars: 1
  rig:
    width: 640
    height: 480
  flight:
    gsd: 0.075
    front_overlap: 0.3
    side_overlap: 0.3
    images: 20
  imaging:
    depth_views: 5
