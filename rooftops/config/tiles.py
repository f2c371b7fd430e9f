"""Parameters of the per-building tiles of a scene mesh (``rooftops tiles``)."""

from __future__ import annotations

from .base import config_class, param, register_section


@config_class
class TileConfig:
    enabled: bool = param(True, doc="split the mesh into per-building tiles (false: one tile holding every face)")
    cell_size: float = param(0.5, min=0, exclusive_min=True, unit="m",
                             doc="edge of the raster cells of the ground model and the footprints; it grows by itself "
                                 "where the mesh would need more than 25 million cells")
    ground: str = param("csf", choices=("csf", "opening"),
                        doc="ground model: csf, the cloth simulation filter (Zhang et al. 2016, as CloudCompare has "
                            "it) on the mesh's points, follows slopes and embankments; opening, a grey opening of the "
                            "lowest heights with a window of ground_window (level ground only: it cuts slopes and "
                            "banks into raised terraces)")
    ground_window: float = param(60.0, min=0, exclusive_min=True, unit="m",
                                 doc="ground opening: the ground is a grey opening of the lowest heights with a window "
                                     "this wide: it must be wider than the widest building (courtyards aside)")
    csf_cloth_resolution: float = param(1.0, min=0.05, max=20, unit="m",
                                        doc="ground csf: spacing of the cloth's particles (about 2 x the points' spacing "
                                            "or coarser; coarser bridges wider buildings, finer follows sharper banks)")
    csf_rigidness: int = param(2, min=1, max=3, choices=(1, 2, 3),
                               doc="ground csf: stiffness of the cloth: 1 steep slopes, 2 terraced or gently sloping "
                                   "ground, 3 flat ground")
    csf_class_threshold: float = param(0.5, min=0.01, max=10, unit="m",
                                       doc="ground csf: points within this of the settled cloth are ground")
    csf_iterations: int = param(500, min=10, max=5000, unit="iterations", doc="ground csf: cloth simulation steps")
    csf_slope_smooth: bool = param(True, doc="ground csf: post-process the cloth on steep slopes (CSF's bSloopSmooth)")
    min_height: float = param(2.0, min=0, unit="m",
                              doc="faces whose centroid is at least this high above the ground are raised (cars and "
                                  "garden walls stay below it)")
    gap: float = param(1.0, min=0, unit="m", doc="raised parts closer than this are one component")
    min_footprint_area: float = param(30.0, min=0, unit="m²",
                                      doc="components whose footprint covers at least this are buildings; the raised "
                                          "faces of smaller ones (trees, cars, sheds) are in no tile")
    min_wall_height: float = param(0.0, min=0, unit="m",
                                   doc="and, when this is above 0, walls: steep faces (over 60° from horizontal) on or "
                                       "beside the footprint of at least this area per metre of its raster outline.  "
                                       "Off by default: reconstructed houses have 0-1.8 (the tiny preset's walls are "
                                       "trimmed away entirely), the raised terrain of the Brighton park 0.07-0.1; 0.2 "
                                       "keeps such terrain out where walls are seen")
    vegetation_exg: float = param(0.06, min=-2, max=2, doc=
                                  "with vertex colours (``rooftops reconstruct`` writes them): a face is green where "
                                  "the excess-green index 2g - r - b of its colour's chromaticity (r + g + b = 1) is "
                                  "at least this; grey and white roofs have about 0, red and brown ones less (brown "
                                  "150/100/60: -0.03), lit grass and leaves more (0.02-0.1 is the sensible range)")
    max_vegetation_share: float = param(0.5, min=0, max=1, doc=
                                        "a candidate whose raised faces are green on more than this share of their "
                                        "area is vegetation (trees, a grassed mound or embankment), no building; "
                                        "1 keeps green candidates, a mossy or green roof may need 0.8 or so")
    margin: float = param(4.0, min=0, unit="m",
                          doc="every face within this of a building's footprint joins the tile of the nearest "
                              "building: a ring of ground for the segmentation to find the ground")
    remesh: bool = param(True, doc=
                         "with the dense points (``rooftops tiles --points``; the workflow passes the reconstruction's "
                         "fused.ply): every building's tile is meshed again from its own points at full density, the "
                         "scene mesh (decimated to reconstruct.mesh.target_faces) only finds the footprints; false, or "
                         "without points: the tiles are cut from the scene mesh")
    mesh_edge: float = param(0.0, min=0, unit="m", doc=
                             "target edge length of the tiles' meshes from the points; 0: three times the sampling distance "
                             "of the points (the square root of the surface area per point: the fusion voxel or the "
                             "depth maps' ground sample distance, whichever is coarser), so the density follows the flight")
    max_tile_faces: int = param(1_000_000, min=1000, unit="faces", doc=
                                "a tile's mesh from the points has at most about this many faces: its edge grows where a "
                                "large building would need more (the memory and time of one segmentation job)")
    render: bool = param(True, doc="write tiles.png, the mesh coloured by tile")


register_section("tiles", TileConfig)
