"""``rooftops evaluate``'s report: ``evaluation.json``, ``evaluation.md`` and, for
label comparisons, ``evaluation.png`` (faces in a matched plane green, wrong
roof faces red, missed roof faces orange).

The Markdown comes from the templates ``templates/evaluation.md.j2`` (labels)
and ``templates/counts.md.j2`` (manual counts).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from rooftops.core.templates import render_template
from rooftops.evaluate.labels import STATE_COLOURS, face_states


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def _deg(x) -> str:
    return "–" if x is None else f"{x:.2f}°"


def labels_markdown(ev: dict, picture: str | None, roofs_picture: str | None) -> str:
    """evaluation.md of a label evaluation; picture links relative to the report's folder."""
    return render_template("rooftops.evaluate", "evaluation.md.j2", ev=ev, picture=picture, roofs_picture=roofs_picture,
                           pct=_pct, deg=_deg)


def counts_markdown(ev: dict, base: Path) -> str:
    """evaluation.md of a counts evaluation; picture links relative to ``base``."""
    return render_template("rooftops.evaluate", "counts.md.j2", ev=ev, pct=_pct, rel=lambda p: os.path.relpath(p, base))


#: ``evaluation.json`` identifies itself with these; its reader
#: (:func:`rooftops.evaluate.aggregate.read_evaluation`) refuses other versions
EVALUATION_FORMAT = "rooftops.evaluation"
EVALUATION_FORMAT_VERSION = 1


def write_report(ev: dict, output, render_config=None) -> list[Path]:
    """``evaluation.json``, ``evaluation.md`` (and ``evaluation.png``) into ``output``."""
    from rooftops.core.outputs import atomic_output

    output = Path(output)
    ev = dict(ev)
    faces = ev.pop("_faces", None)
    with atomic_output(output, "evaluate") as tmp:
        picture = roofs_picture = None
        if ev["kind"] == "labels":
            pred, truth = faces
            if render_config is not None and render_config.enabled:
                from rooftops.core.render import render_png

                state = face_states(truth.label, pred.roof_plane, ev["scores"]["matches"])
                render_png(tmp / "evaluation.png", pred.vertices, pred.faces, STATE_COLOURS[state], render_config,
                           outline_labels=pred.roof_plane)
                picture = "evaluation.png"
            if (pred.path / "roofs.png").exists():
                roofs_picture = os.path.relpath(pred.path / "roofs.png", output.resolve())
            text = labels_markdown(ev, picture, roofs_picture)
        else:
            text = counts_markdown(ev, output.resolve())
        (tmp / "evaluation.json").write_text(json.dumps({"format": EVALUATION_FORMAT, "format_version": EVALUATION_FORMAT_VERSION, **ev}, indent=1))
        (tmp / "evaluation.md").write_text(text)
        written = sorted(p.name for p in tmp.iterdir())
    return [output / n for n in written]
