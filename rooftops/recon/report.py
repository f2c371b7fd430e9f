"""The reconstruction report (``reconstruction.md``): the run's own figures.

Images given, usable and registered, reprojection error, track length, GPS
residuals, the rig, the ground sample distance, skipped and unregistered
images, seconds and memory per stage, and a picture of the mesh.  Errors
against a synthetic dataset's ground truth are not part of it: they are an
evaluation step (``rooftops evaluate-reconstruction``,
:mod:`rooftops.evaluate.reconstruction`: ``truth.json`` / ``truth.md``).
"""

from __future__ import annotations


def _fmt(x, unit="", digits=3):
    return "–" if x is None else f"{x:.{digits}g}{unit}"


def report_markdown(report: dict, pictures: list[str]) -> str:
    """reconstruction.md: the template ``rooftops/recon/templates/reconstruction.md.j2``."""
    from rooftops.core.templates import render_template

    text = render_template("rooftops.recon", "reconstruction.md.j2", report=report, pictures=pictures, fmt=_fmt)
    return text.rstrip("\n") + "\n"
