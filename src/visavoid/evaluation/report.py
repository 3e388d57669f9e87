"""The benchmark's page: one HTML file with, per system, a table of every headline figure
beside its baselines, the paper's figure, the target, the 95 % interval and whether the
target was met, and the pictures the run drew.

A figure is a row record (`row`): its value is a `protocol.rate` record (k of n with its
Wilson interval) or a plain number; baselines are label -> value. The page has no script
and no outside resource: it opens from the folder it lies in.

>>> from visavoid.evaluation.protocol import rate
>>> r = row("flow", "success, office", rate(8, 10), baselines={"standstill": rate(0, 10)},
...         target="≥ 85 %", met=False)
>>> cell(r["value"]), cell(r["baselines"]["standstill"])
('80 % [49-94] (8/10)', '0 % [0-28] (0/10)')
"""

from __future__ import annotations

import html
import os
from collections.abc import Sequence
from pathlib import Path

from visavoid.evaluation.protocol import format_rate

#: the systems in page order, with their headings
SYSTEMS = {
    "flow": "Optical flow → heading rate (NNOA), ground trials",
    "mrf": "Single image → obstacle map → manoeuvre (region MRF), aerial trials and Table I",
    "fumebot": "FumeBot: camera frame → WASD key (CNN), course tests",
    "real": "Real camera images: the simulator-trained single-image models on real photos",
}


def row(
    system: str,
    figure: str,
    value,
    *,
    baselines: dict | None = None,
    paper: str | None = None,
    target: str | None = None,
    met: bool | None = None,
    note: str = "",
) -> dict:
    """One figure of the page: `value` (a rate record or a number) with its `baselines`
    (label -> value), the paper's figure, the target and whether it was `met` (None: no
    target)."""
    if system not in SYSTEMS:
        raise ValueError(f"Unknown system {system!r}; one of {sorted(SYSTEMS)}.")
    return {
        "system": system,
        "figure": figure,
        "value": value,
        "baselines": dict(baselines or {}),
        "paper": paper,
        "target": target,
        "met": met,
        "note": note,
    }


def cell(value) -> str:
    """A value as the table shows it: a rate with its interval and counts, a share in
    percent, a number as it is."""
    if value is None:
        return "–"
    if isinstance(value, dict) and "k" in value and "n" in value:
        return format_rate(value)
    if isinstance(value, dict) and "share" in value:
        return f"{100 * value['share']:.1f} %"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def _met(met: bool | None) -> str:
    if met is None:
        return '<td class="na">–</td>'
    return '<td class="met">met</td>' if met else '<td class="missed">not met</td>'


def write_report(results: dict, path: Path) -> Path:
    """Write the page for `results` (the benchmark's results.json: "rows", "figures" as
    system -> [(caption, file)], "command", "scale", "test_seed", "seconds") to `path`;
    pictures are linked relative to the page's folder."""
    path = Path(path)
    esc = html.escape
    parts = [
        "<!doctype html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>visavoid benchmark ({esc(str(results.get('scale', '')))})</title>",
        "<style>",
        "body{font-family:system-ui,sans-serif;margin:2em auto;max-width:78em;color:#222}",
        "table{border-collapse:collapse;margin:1em 0;font-size:0.92em}",
        "th,td{border:1px solid #bbb;padding:0.3em 0.6em;text-align:left;vertical-align:top}",
        "th{background:#eee}.met{background:#d8f0d8}.missed{background:#f6d6d6}",
        "td:nth-child(2){white-space:nowrap}.na{color:#888}figure{display:inline-block;margin:0.5em;max-width:36em}",
        "figure img{max-width:100%;border:1px solid #ccc}code{background:#f4f4f4}",
        "</style></head><body>",
        "<h1>visavoid benchmark</h1>",
        f"<p>Scale <b>{esc(str(results.get('scale', '')))}</b>, test world seeds from "
        f"<b>{esc(str(results.get('test_seed', '')))}</b> (reserved: no development run uses "
        f"them), {esc(str(results.get('seconds', '')))} s. Command: "
        f"<code>{esc(str(results.get('command', '')))}</code></p>",
        "<p>Rates are shown as share [95 % Wilson interval] (successes/trials). No choice "
        "was made on these test seeds (the trainers choose on validation splits); every "
        "baseline ran in the same run, from the same starts.</p>",
    ]
    rows: Sequence[dict] = results.get("rows", [])
    figures = results.get("figures", {})
    for system, heading in SYSTEMS.items():
        mine = [r for r in rows if r["system"] == system]
        if not mine and not figures.get(system):
            continue
        parts.append(f'<h2 id="{system}">{esc(heading)}</h2>')
        if mine:
            parts.append(
                '<table class="figures"><thead><tr><th>figure</th><th>value</th>'
                "<th>baselines (same run)</th><th>paper</th><th>target</th><th>met</th>"
                "</tr></thead><tbody>"
            )
            for r in mine:
                base = "<br>".join(
                    f"{esc(label)}: {esc(cell(v))}" for label, v in r["baselines"].items()
                )
                note = f"<br><small>{esc(r['note'])}</small>" if r.get("note") else ""
                parts.append(
                    f"<tr><td>{esc(r['figure'])}{note}</td><td>{esc(cell(r['value']))}</td>"
                    f"<td>{base or '–'}</td><td>{esc(r['paper'] or '–')}</td>"
                    f"<td>{esc(r['target'] or '–')}</td>{_met(r['met'])}</tr>"
                )
            parts.append("</tbody></table>")
        for caption, file in figures.get(system, []):
            rel = os.path.relpath(Path(file), path.parent)
            parts.append(
                f'<figure><img src="{esc(rel)}" alt="{esc(caption)}">'
                f"<figcaption>{esc(caption)}</figcaption></figure>"
            )
    parts.append("</body></html>")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return path


def rows_markdown(rows: Sequence[dict]) -> str:
    """The rows as one markdown table (for the README and the terminal)."""
    lines = [
        "| system | figure | value [95 % CI] | baselines | paper | target | met |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        base = "; ".join(f"{label} {cell(v)}" for label, v in r["baselines"].items())
        met = "–" if r["met"] is None else ("met" if r["met"] else "**not met**")
        lines.append(
            f"| {r['system']} | {r['figure']} | {cell(r['value'])} | {base or '–'} | "
            f"{r['paper'] or '–'} | {r['target'] or '–'} | {met} |"
        )
    return "\n".join(lines)


__all__ = ["SYSTEMS", "cell", "row", "rows_markdown", "write_report"]
