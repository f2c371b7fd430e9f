"""Parameters of the images of a result (segments.png, roofs.png, tiles.png)."""

from __future__ import annotations

from .base import config_class, param


@config_class
class RenderConfig:
    enabled: bool = param(True, doc="write segments.png and roofs.png")
    width: int = param(1200, min=1, max=8192, unit="px", doc="image width")
    height: int = param(900, min=1, max=8192, unit="px", doc="image height")
    azimuth_deg: float = param(210.0, min=-360, max=360, unit="deg",
                               doc="viewing direction: azimuth clockwise from north")
    elevation_deg: float = param(35.0, min=-90, max=90, unit="deg",
                                 doc="viewing direction: elevation above the horizon")
    fov_deg: float = param(30.0, min=0, max=180, exclusive_min=True, exclusive_max=True, unit="deg",
                           doc="vertical field of view of the pinhole camera")
