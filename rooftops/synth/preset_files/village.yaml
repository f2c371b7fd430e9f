# A village on a slope (issue: slope-aware ground model): 22 houses of mixed
# archetypes on plots along two crossing roads and 5 sheds (10-20 m², below
# tiles.min_footprint_area) behind some of them, over a 350 m square; 140 trees,
# most in 6 copses; the ground rises 3° towards the north-east and steps up at
# two 3 m embankments (terrace edges, 4 m run) and over one 4 m mound.  The
# ground is meshed at 2.5 m (scene.terrain_edge).  The flight: 800x600 at GSD
# 7 cm (37 m altitude) with 70 % / 50 % overlap over the whole village: 1,950
# images (390 exposures; rendering time: synthetic/README.md).  The scene mesh
# alone, with its ground truth, in seconds: rooftops.synth.presets.preset_scene.
archetypes: [gable, hip, flat, mansard, cross_gable, dormer, chimney, complex, gable, hip, gable]
synth:
  scene:
    layout: village
    village_size: 350.0
    village_buildings: 22
    village_sheds: 5
    village_roads: 2
    trees: 140
    tree_groups: 6
    cars: 8
    slope_deg: 3.0
    slope_azimuth_deg: 45.0
    embankments: 2
    embankment_height: 3.0
    embankment_width: 4.0
    mounds: 1
    mound_height: 4.0
    mound_radius: 15.0
  rig:
    width: 800
    height: 600
  flight:
    gsd: 0.07
    front_overlap: 0.7
    side_overlap: 0.5
