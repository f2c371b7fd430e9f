# A trap for image matching (issue 12): two buildings 60 m apart on ground whose
# texture repeats every 74.6 m in x and y (scene.ground_period_m), as rows of
# identical fields or car parks repeat in real flights.  Exact GPS.  The flight:
# three north-south lines of three exposures (45 images) at 800x600, GSD 7.5 cm
# (40 m altitude), 42 m apart with 30 % side overlap: the west line over one
# building, the east line over the other, the middle line over open ground; the
# outer lines lie 84 m apart, about one texture period.
archetypes: [gable, hip]
synth:
  scene:
    spacing: 60.0
    ground_period_m: 74.6
    trees: 2
    cars: 2
  rig:
    width: 800
    height: 600
  flight:
    gsd: 0.075
    front_overlap: 0.667
    side_overlap: 0.3
    images: 45
