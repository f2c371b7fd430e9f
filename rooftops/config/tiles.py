"""Parameters of the per-building tiles of a scene mesh (``rooftops tiles``)."""

from __future__ import annotations

from .base import config_class, param, register_section


@config_class
class TileConfig:
    enabled: bool = param(True, doc="split the mesh into per-building tiles (false: one tile holding every face)")
    cell_size: float = param(0.5, min=0, exclusive_min=True, unit="m",
                             doc="edge of the raster cells of the ground model and the footprints; it grows by itself "
                                 "where the mesh would need more than 25 million cells")
    ground_window: float = param(60.0, min=0, exclusive_min=True, unit="m",
                                 doc="the ground is a grey opening of the lowest heights with a window this wide: it "
                                     "must be wider than the widest building (courtyards aside)")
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
    render: bool = param(True, doc="write tiles.png, the mesh coloured by tile")


register_section("tiles", TileConfig)
