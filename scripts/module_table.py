"""Print the module tables of docs/architecture.md ("The modules"): per package,
each module with the first paragraph of its docstring.

    python scripts/module_table.py   # paste over the section when modules change

tests/test_architecture.py fails when a module is missing from the page.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "rooftops"
#: the packages in layer order (docs/architecture.md, "Layers")
ORDER = ("config", "core", "recon", "synth", "segment", "roofs", "export", "evaluate", "tiles")


def main() -> None:
    for pkg in ORDER:
        print(f"\n**`rooftops/{pkg}/`**\n")
        print("| module | what it is |\n|---|---|")
        for path in sorted((PACKAGE / pkg).glob("*.py")):
            text = path.read_text()
            if path.name == "__init__.py" and not text.strip():
                continue
            doc = ast.get_docstring(ast.parse(text)) or ""
            print(f"| `{path.name}` | {' '.join(doc.split(chr(10) * 2)[0].split())} |")


if __name__ == "__main__":
    main()
