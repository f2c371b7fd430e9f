"""Render the contact sheets of the synthetic presets into docs/img/ (README pictures).

    .venv/bin/python docs/make_contact_sheets.py [--names gable hip ...]
"""

import argparse
from pathlib import Path

from rooftops.synth.dataset import render_contact_sheet
from rooftops.synth.presets import resolve

DOCS = Path(__file__).resolve().parent
NAMES = ["flat", "gable", "hip", "mansard", "cross_gable", "dormer", "complex", "chimneys"]

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--names", nargs="*", default=NAMES)
    args = parser.parse_args()
    for name in args.names:
        _, spec, config = resolve(name)
        out = render_contact_sheet(DOCS / "img" / f"contact_{name}.jpg", spec, config)
        print(out)
