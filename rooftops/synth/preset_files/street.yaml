# A street block for batch runs: six buildings of different archetypes, 8 m apart.
archetypes: [gable, hip, flat, mansard, dormer, complex]
synth:
  scene:
    trees: 8
    cars: 4
