"""Progress lines: a stage's line with its time, and progress notes (i/n, ETA) inside it."""

import io
import time

from rooftops.core.progress import Progress, eta_line


def test_stage_line_and_notes():
    out = io.StringIO()
    p = Progress(stream=out)
    p.stage("quick")
    p.done("(3 things)")
    p.stage("features")
    p.note(eta_line(4, 20, time.perf_counter() - 2.0, "images"))
    p.done("(20 images)")
    p.stage("broken")
    p.note("1/2")
    p.fail()
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("[rooftops] quick ... ") and lines[0].endswith(" s (3 things)")
    assert lines[1] == "[rooftops] features ..."
    assert lines[2].startswith("[rooftops]   features: 4/20 images, 2 s, ETA 8 s")
    assert lines[3].startswith("[rooftops] features done in ") and lines[3].endswith(" s (20 images)")
    assert lines[4:] == ["[rooftops] broken ...", "[rooftops]   broken: 1/2", "[rooftops] broken failed"]
    assert set(p.timings) == {"quick", "features"}


def test_quiet_prints_nothing():
    out = io.StringIO()
    p = Progress(quiet=True, stream=out)
    p.stage("a")
    p.note("1/2")
    p.done()
    assert out.getvalue() == ""


def test_eta_line():
    assert eta_line(0, 5, time.perf_counter()).endswith("ETA –")
    assert eta_line(5, 5, time.perf_counter() - 1.0, "views") == "5/5 views, 1 s, ETA 0 s"
