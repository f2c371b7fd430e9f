"""The reconstruction report: statistics, and errors against synthetic ground truth.

With a synthetic dataset (``dataset.json`` + ``gt/``): camera position and
rotation errors after alignment (the run's ENU frame and the dataset's are
related by their geographic origins), and mesh accuracy / completeness /
F-score at τ = 5, 10, 20 cm on the roof surfaces and on all building
surfaces (:func:`rooftops.evaluate.surface.surface_scores`).  The true scene
mesh is also written into the run's frame (``truth/scene.ply``, labels kept)
so ``rooftops evaluate`` can score a segmentation of the reconstructed mesh.
"""

from __future__ import annotations

from rooftops.evaluate.surface import TAUS  # FIXME layer


def _fmt(x, unit="", digits=3):
    return "–" if x is None else f"{x:.{digits}g}{unit}"


def report_markdown(report: dict, pictures: list[str]) -> str:
    s = report["sparse"]
    lines = [
        f"# Reconstruction of {report['images']}",
        "",
        f"rooftops {report['rooftops_version']}; run folder `{report['run']}`.",
        "",
        "| images given | usable | registered | mean reprojection error | mean track length | 3D points | GPS residual (median / max) | frame |",
        "|---:|---:|---:|---:|---:|---:|---:|---|",
        f"| {s.get('images_given', '–')} | {s.get('images_usable', '–')} | {s.get('registered', '–')} ({_fmt(100 * s.get('registered_fraction', 0), ' %')}) | "
        f"{_fmt(s.get('mean_reprojection_error_px'), ' px')} | {_fmt(s.get('mean_track_length'))} | {s.get('points3d', '–')} | "
        f"{_fmt(s.get('gps_residual_median_m'), ' m')} / {_fmt(s.get('gps_residual_max_m'), ' m')} | {s.get('frame', '–')} |",
        "",
    ]
    rig = s.get("rig") or {}
    if rig.get("used"):
        poses = {"given": "as given" + (", refined by bundle adjustment" if rig.get("refined") else ", kept fixed"),
                 "estimated": "estimated from the reconstruction, then refined"}.get(rig.get("poses"), rig.get("poses"))
        lines += [(f"Rig ({rig.get('source')}: `{rig.get('origin')}`): {rig.get('sensors')} cameras, {rig.get('frames')} exposures "
                   f"of up to {rig.get('max_images_per_frame')} images posed as one; sensor poses {poses}."), ""]
    elif rig:
        lines += [f"Rig: none used ({rig.get('note') or rig.get('how') or 'none known'}).", ""]
    if s.get("gsd_m"):
        lines += [f"Ground sample distance (nadir, median): {s['gsd_m'] * 100:.2f} cm.", ""]
    if s.get("skipped"):
        lines += ["Skipped images: " + "; ".join(f"`{n}` ({r})" for n, r in s["skipped"]), ""]
    if s.get("unregistered"):
        lines += ["Not registered: " + ", ".join(f"`{n}`" for n in s["unregistered"]), ""]
    lines += ["| stage | seconds | peak memory |", "|---|---:|---:|"]
    for name, st in report["stages"].items():
        lines.append(f"| {name} | {st['seconds']:.1f} | {st['peak_rss_gib']:.2f} GiB |")
    lines.append("")
    t = report.get("truth")
    if t:
        lines += ["## Against the ground truth", "", f"Dataset `{t['dataset']}`."]
        if "cameras" in t:
            c = t["cameras"]
            lines += [
                "",
                f"Cameras ({c['compared']}): position error median {_fmt(c['position_error_m']['median'], ' m')}, max "
                f"{_fmt(c['position_error_m']['max'], ' m')} ({_fmt(100 * (c['position_error_of_altitude']['max'] or 0), ' %')} of the "
                f"{c['flight_altitude_m']:.1f} m flight altitude); rotation error median {_fmt(c['rotation_error_deg']['median'], '°')}, max "
                f"{_fmt(c['rotation_error_deg']['max'], '°')}.",
            ]
        if "surface" in t:
            lines += ["", "| surface | τ | accuracy | completeness | F-score |", "|---|---:|---:|---:|---:|"]
            for part, sc in t["surface"].items():
                for tau in TAUS:
                    k = f"{tau:g}"
                    lines.append(f"| {part} | {tau * 100:.0f} cm | {100 * sc['accuracy'][k]:.1f} % | {100 * sc['completeness'][k]:.1f} % | {100 * sc['fscore'][k]:.1f} % |")
        if "note" in t:
            lines += ["", t["note"]]
        lines.append("")
    for p in pictures:
        lines += [f"![{p}]({p})", ""]
    return "\n".join(lines)
