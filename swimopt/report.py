"""Self-contained HTML reports built only from stored results (never solving).

``write_report([solution.h5, ...], report.html)`` reads the results (schema in
:mod:`swimopt.result`), renders each section whose series are present, embeds every figure
as an inline SVG (and a PNG fallback) and also writes the figures to ``figures/`` beside the
report as PNG and SVG. Sections are small functions ``section(results, fig) -> html | None``
listed in :data:`SECTIONS`; a section returns None when its data are absent.
"""
from __future__ import annotations

import html
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .result import Result, atomic_path

__all__ = ["write_report", "SECTIONS", "Figures"]


@dataclass
class Figures:
    """Collects matplotlib figures: saves PNG + SVG files and returns inline HTML."""

    folder: Path
    names: list[str] = field(default_factory=list)

    def add(self, fig, name: str, caption: str) -> str:
        import matplotlib.pyplot as plt

        self.folder.mkdir(parents=True, exist_ok=True)
        base = self.folder / name
        for ext in ("png", "svg"):
            with atomic_path(base.with_suffix(f".{ext}")) as tmp:
                fig.savefig(tmp, format=ext, dpi=110, bbox_inches="tight")
        buf = io.StringIO()
        fig.savefig(buf, format="svg", bbox_inches="tight")
        plt.close(fig)
        self.names.append(name)
        svg = buf.getvalue()
        svg = svg[svg.find("<svg"):]          # drop the XML prolog inside HTML
        return (f'<figure id="fig-{html.escape(name)}">{svg}'
                f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _figure(w=6.4, h=3.6):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(w, h))


def _table(rows: Sequence[Sequence[object]], header: Sequence[str]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


# -- sections -----------------------------------------------------------------------------

# Measured passive glide drag (REFERENCE.md §10.1): D = k v^n, with the source.
GLIDE_MEASURED = (
    ("Narita et al. 2017, J Biomech 54:123 (flume)", 23.5, 2.0),
    ("Cortesi et al. 2024, JSSM 23:17", 25.0, 2.0),
    ("Haskins et al. 2024, Eur J Comput Mech (tow fit)", 20.0, 2.32),
)


def section_glide(results: Sequence[Result], figs: Figures) -> str | None:
    glide = [r for r in results if r.kind == "glide_drag"]
    if not glide:
        return None
    fig, ax = _figure()
    v_all = np.concatenate([r.series["speed"].values[:, 0] for r in glide])
    vv = np.linspace(max(0.0, v_all.min() * 0.9), v_all.max() * 1.05, 100)
    for label, k, n in GLIDE_MEASURED:
        ax.plot(vv, k * vv ** n, "--", lw=1, label=f"measured: {label}")
    rows = []
    for r in glide:
        v = r.series["speed"].values[:, 0]
        d = r.series["drag"].values[:, 0]
        ax.plot(v, d, "o-", lw=2, label=f"swimopt: {r.name}")
        for vi, di in zip(v, d):
            refs = [k * vi ** n for _, k, n in GLIDE_MEASURED]
            rows.append((r.name, float(vi), float(di), float(min(refs)), float(max(refs))))
    ax.set_xlabel("glide speed (m/s)")
    ax.set_ylabel("passive drag (N)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    out = ["<h2>Passive glide drag</h2>",
           "<p>Streamlined glide (arms overhead, legs extended), fully submerged, SWUM "
           "coefficients of the Swumsuit sample (not tuned to the measurements).</p>",
           figs.add(fig, "glide_drag", "Passive drag against speed, swimopt and measured "
                    "passive-drag fits (REFERENCE.md §10.1)."),
           _table(rows, ("result", "speed (m/s)", "drag (N)", "measured min (N)",
                         "measured max (N)"))]
    return "\n".join(out)


def section_scalars(results: Sequence[Result], figs: Figures) -> str | None:
    rows = [(r.name, k, v, u) for r in results for k, (v, u) in sorted(r.scalars.items())]
    if not rows:
        return None
    return "<h2>Summary values</h2>" + _table(rows, ("result", "quantity", "value", "unit"))


def section_provenance(results: Sequence[Result], figs: Figures) -> str | None:
    parts = ["<h2>Provenance</h2>"]
    for r in results:
        p = dict(r.provenance)
        rows = [("kind", r.kind), ("created (UTC)", p.get("created_utc", "")),
                ("git commit", p.get("git_commit", "")), ("command", p.get("command", "")),
                ("platform", p.get("platform", "")), ("python", p.get("python", ""))]
        rows += [(f"package {k}", v) for k, v in (p.get("packages") or {}).items()]
        rows += [(f"input {k} (sha256)", v) for k, v in (p.get("inputs") or {}).items()]
        rows += [(f"solver {k}", json.dumps(v, default=str)[:300])
                 for k, v in r.solver.items()]
        parts.append(f"<h3>{html.escape(r.name)}</h3>" + _table(rows, ("item", "value")))
        if p.get("problem_text"):
            parts.append("<details><summary>problem file</summary><pre>"
                         f"{html.escape(p['problem_text'])}</pre></details>")
    return "\n".join(parts)


SECTIONS: list[Callable[[Sequence[Result], Figures], str | None]] = [
    section_glide,
    section_scalars,
    section_provenance,
]

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1000px;margin:2em auto;padding:0 1em;
color:#222}h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;
margin-top:2em}table{border-collapse:collapse;font-size:.85em;margin:.5em 0}
td,th{border:1px solid #ddd;padding:.2em .5em;text-align:left}th{background:#f4f4f4}
figure{margin:1em 0}figure svg{max-width:100%;height:auto}figcaption{font-size:.85em;
color:#555}pre{background:#f8f8f8;padding:.5em;overflow:auto;font-size:.8em}
"""


def write_report(paths: Sequence[str | Path], out: str | Path) -> Path:
    """Build the HTML report of the stored results ``paths`` into ``out``."""
    out = Path(out)
    results = [Result.load(p) for p in paths]
    figs = Figures(out.parent / "figures")
    body = [s(results, figs) for s in SECTIONS]
    title = ", ".join(r.name for r in results)
    doc = ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
           f"<title>swimopt report: {html.escape(title)}</title><style>{_CSS}</style>"
           "</head><body>"
           f"<h1>swimopt report: {html.escape(title)}</h1>"
           + "\n".join(b for b in body if b) + "</body></html>")
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        tmp.write_text(doc, encoding="utf-8")
    return out
