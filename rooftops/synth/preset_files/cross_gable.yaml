# One cross_gable building (parameters drawn from the seed) with its clutter, trees and cars;
# the default rig (5 cameras, 1600x1200) and flight (GSD 3 cm, 80 % / 60 % overlap); as many images as the plan needs.
archetypes: [cross_gable]
