# A kite-like flight without GPS but with ground control points: the tiny
# preset's house and flight (20 images at 640x480, GSD 7.5 cm), no GPS EXIF,
# five 1 m checkerboard markers on the ground with DIR/gcp_list.txt
# (OpenDroneMap's format), and the images tagged EXIF Orientation 6 (a
# portrait-held camera: the pixels are the sensor's, the tag says "turn").
archetypes: [gable]
synth:
  scene:
    trees: 2
    cars: 1
    gcps: 5
  rig:
    width: 640
    height: 480
  flight:
    gsd: 0.075
    front_overlap: 0.3
    side_overlap: 0.3
    images: 20
    gps: false
  imaging:
    depth_views: 5
    exif_orientation: 6
