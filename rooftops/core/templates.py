"""Reports from jinja2 templates: ``render_template(package, name, **context)``.

A package keeps its templates in its own ``templates/`` folder (package data),
e.g. ``rooftops/evaluate/templates/summary.md.j2``.  Templates ending in
``.html.j2`` are autoescaped; all of them fail on an undefined variable.
Helpers (number formats, escaping) are handed in with the context.
"""

from __future__ import annotations

from functools import lru_cache


@lru_cache(maxsize=None)
def _environment(package: str):
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader(package, "templates"),
        autoescape=jinja2.select_autoescape(enabled_extensions=("html.j2",), default_for_string=False),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


def render_template(package: str, name: str, **context) -> str:
    """The text of template ``name`` of ``package`` (e.g. ``"rooftops.evaluate"``) rendered with ``context``."""
    return _environment(package).get_template(name).render(**context)
