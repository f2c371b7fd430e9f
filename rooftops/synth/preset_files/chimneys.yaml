# Explicit buildings with roof clutter: a gable house with a chimney and a flat
# block with a water tank and an antenna (the thesis removed such objects by hand).
buildings:
  - archetype: gable
    params: {L: 14.0, W: 9.0, H: 5.5, pitch: 38.0}
    position: [0.0, 0.0]
    overhang: 0.4
    clutter:
      - {kind: chimney, plane: 0, at: [0.7, 0.5], size: [0.8, 0.8], height: 1.2}
  - archetype: flat
    params: {L: 18.0, W: 12.0, H: 9.0, parapet: 0.8}
    position: [24.0, 2.0]
    rotation_deg: 5.0
    clutter:
      - {kind: tank, plane: 0, at: [0.3, 0.6], size: [2.4, 2.4], height: 1.8}
      - {kind: antenna, plane: 0, at: [0.75, 0.3], size: [0.12, 0.12], height: 2.5}
