"""HTML pieces of the report: every value escaped (html.escape), numbers kept short."""

from __future__ import annotations

import html
from collections.abc import Sequence

import numpy as np


def esc(x) -> str:
    return html.escape(str(x), quote=True)


def fmt(v) -> str:
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return "nan" if not np.isfinite(v) else f"{float(v):.4g}"
    if isinstance(v, np.ndarray | list | tuple):
        return "[" + ", ".join(fmt(x) for x in np.ravel(v)) + "]"
    return str(v)


def html_table(headers: Sequence[str], rows: Sequence[Sequence], cls: str = "") -> str:
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{esc(fmt(c))}</td>" for c in r) + "</tr>\n"
                   for r in rows)
    return (f'<table class="{esc(cls)}"><thead><tr>{head}</tr></thead><tbody>\n{body}'
            "</tbody></table>")


def kv_table(pairs: Sequence[tuple[str, object]]) -> str:
    return "<table class=kv>" + "".join(f"<tr><th>{esc(k)}</th><td>{esc(fmt(v))}</td></tr>"
                                        for k, v in pairs) + "</table>"


CSS = """body{font-family:sans-serif;margin:1.5em;max-width:1400px}
table{border-collapse:collapse;margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:2px 7px;
font-size:13px;text-align:right}th{background:#f2f2f2}.kv th,.kv td{text-align:left}
img{max-width:100%;border:1px solid #ddd}pre{background:#f7f7f7;padding:.5em;font-size:12px}
.note{background:#fff6d5;border-left:4px solid #e0b000;padding:.4em .8em}"""


def html_page(title: str, body: str) -> str:
    return (f"<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8><title>{esc(title)}"
            f"</title><style>{CSS}</style></head><body>\n{body}\n</body></html>\n")
