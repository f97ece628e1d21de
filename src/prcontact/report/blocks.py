"""The report's document model: blocks of text, tables and figures, written as
Markdown and as one self-contained HTML page (figures embedded as data URIs)."""

from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass
from pathlib import Path

CSS = """
body { font-family: system-ui, sans-serif; max-width: 70em; margin: 2em auto;
       padding: 0 1em; line-height: 1.45; color: #222; }
h1 { font-size: 1.6em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eef; } td:first-child, th:first-child { text-align: left; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""


@dataclass(frozen=True)
class _Block:
    kind: str  # "h1", "h2", "p", "table", "figure", "html" (in the HTML page only)
    text: str = ""
    header: tuple[str, ...] = ()
    rows: tuple[tuple[str, ...], ...] = ()
    path: Path | None = None


def pct(value: float | None, decimals: int = 1) -> str:
    """A fraction as a percentage, ``"12.3 %"`` (``"n/a"`` for None or NaN).

    Parameters
    ----------
    value : float or None
        The fraction.
    decimals : int
        Decimals of the percentage.

    Returns
    -------
    str
        The formatted percentage.
    """
    if value is None or not math.isfinite(float(value)):
        return "n/a"
    return f"{100.0 * float(value):.{decimals}f} %"


def _with_interval(value: float, lo: float, hi: float) -> str:
    if not math.isfinite(lo) or not math.isfinite(hi):
        return pct(value)
    return f"{pct(value)} ({100 * lo:.1f}-{100 * hi:.1f})"


def _figure(figures: dict[str, list[Path]], stem: str, caption: str) -> list[_Block]:
    png = [p for p in figures.get(stem, []) if p.suffix == ".png"]
    return [_Block("figure", text=caption, path=png[0])] if png else []


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _markdown(blocks: list[_Block], root: Path) -> str:
    out = []
    for b in blocks:
        if b.kind in ("h1", "h2", "h3"):
            out.append("#" * int(b.kind[1]) + " " + b.text)
        elif b.kind == "p":
            out.append(b.text)
        elif b.kind == "table":
            out.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
            out.append("|" + "|".join("---" for _ in b.header) + "|")
            out.extend("| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows)
        elif b.kind == "figure" and b.path is not None:
            rel = b.path.relative_to(root).as_posix()
            svg = b.path.with_suffix(".svg").relative_to(root).as_posix()
            out.append(f"![{b.text}]({rel})\n\n*{b.text}* ([SVG]({svg}))")
        out.append("")
    return "\n".join(out)


def _inline_code(text: str) -> str:
    """Escape for HTML and turn `code` spans into <code> elements."""
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def _html(blocks: list[_Block], title: str) -> str:
    out = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{CSS}</style>",
        "</head>",
        "<body>",
    ]
    for b in blocks:
        if b.kind in ("h1", "h2", "h3"):
            out.append(f"<{b.kind}>{_inline_code(b.text)}</{b.kind}>")
        elif b.kind == "p":
            out.append(f"<p>{_inline_code(b.text)}</p>")
        elif b.kind == "table":
            out.append("<table>")
            out.append("<tr>" + "".join(f"<th>{_inline_code(h)}</th>" for h in b.header) + "</tr>")
            out.extend(
                "<tr>" + "".join(f"<td>{_inline_code(c)}</td>" for c in row) + "</tr>"
                for row in b.rows
            )
            out.append("</table>")
        elif b.kind == "html":
            out.append(b.text)
        elif b.kind == "figure" and b.path is not None:
            data = base64.b64encode(b.path.read_bytes()).decode("ascii")
            caption = _inline_code(b.text)
            out.append(
                f'<figure><img alt="{html.escape(b.text)}" '
                f'src="data:image/png;base64,{data}">'
                f"<figcaption>{caption}</figcaption></figure>"
            )
    out += ["</body>", "</html>", ""]
    return "\n".join(out)
