"""Thresholds of the evaluation against ground truth (``rooftops evaluate``)."""

from __future__ import annotations

from .base import config_class, param, register_section


@config_class
class EvaluateConfig:
    overlap: float = param(0.5, min=0, max=1, exclusive_min=True,
                           doc="a true and a predicted plane match when their overlap is at least this share of the "
                               "area of each (ISPRS benchmark: 0.5)")
    relation: float = param(0.1, min=0, max=1, exclusive_min=True,
                            doc="overlaps of at least this share of either plane's area relate two planes (for the "
                                "1:M, N:1, N:M counts)")
    large_plane_area: float = param(10.0, min=0, unit="m²", doc="planes above this area are also scored separately")
    transfer_max_distance: float = param(0.5, min=0, unit="m",
                                         doc="labels of a different mesh transfer to faces at most this far (mesh "
                                             "units) from it; farther faces count as not roof")
    label_property: str = param("gt_plane", doc="name of the integer face property of a labelled PLY")


register_section("evaluate", EvaluateConfig)
