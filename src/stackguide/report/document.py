"""A report as a list of blocks rendered twice: Markdown, and a self-contained HTML page.

Building the document from blocks (headings, paragraphs, tables, figures) instead of converting
Markdown keeps both renderings exact without a Markdown parser: paragraphs know only inline
`code` spans and **bold**. The HTML embeds every figure as a base64 data URI, so the page is one
file that opens anywhere.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

_INLINE = re.compile(r"`([^`]+)`|\*\*([^*]+)\*\*")


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Bullets:
    items: Sequence[str]


@dataclass(frozen=True)
class Table:
    """Rows of already formatted cells under ``columns``."""

    columns: Sequence[str]
    rows: Sequence[Sequence[str]]
    caption: str = ""


@dataclass(frozen=True)
class Figure:
    """An image file, given relative to the report's folder."""

    path: str
    caption: str
    width_percent: int = 90


@dataclass(frozen=True)
class Code:
    text: str


@dataclass
class Document:
    title: str
    blocks: list = field(default_factory=list)

    def add(self, *blocks: Heading | Paragraph | Bullets | Table | Figure | Code) -> Document:
        self.blocks.extend(blocks)
        return self

    # ------------------------------------------------------------------ markdown
    def to_markdown(self) -> str:
        out = [f"# {self.title}", ""]
        for b in self.blocks:
            if isinstance(b, Heading):
                out += [f"{'#' * b.level} {b.text}", ""]
            elif isinstance(b, Paragraph):
                out += [b.text, ""]
            elif isinstance(b, Bullets):
                out += [f"- {item}" for item in b.items] + [""]
            elif isinstance(b, Table):
                if b.caption:
                    out += [f"*{b.caption}*", ""]
                out.append("| " + " | ".join(b.columns) + " |")
                out.append("|" + "|".join("---" for _ in b.columns) + "|")
                out += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows]
                out.append("")
            elif isinstance(b, Figure):
                out += [f"![{b.caption}]({b.path})", "", f"*{b.caption}*", ""]
            elif isinstance(b, Code):
                out += ["```", b.text.rstrip("\n"), "```", ""]
            else:
                raise TypeError(f"unknown report block {b!r}")
        return "\n".join(out).rstrip("\n") + "\n"

    # ------------------------------------------------------------------ html
    def to_html(self, folder: Path) -> str:
        """The page with figures read from ``folder`` (the report's folder) and embedded."""
        body = [f"<h1>{html.escape(self.title)}</h1>"]
        for b in self.blocks:
            if isinstance(b, Heading):
                body.append(f"<h{b.level}>{_inline_html(b.text)}</h{b.level}>")
            elif isinstance(b, Paragraph):
                body.append(f"<p>{_inline_html(b.text)}</p>")
            elif isinstance(b, Bullets):
                items = "".join(f"<li>{_inline_html(i)}</li>" for i in b.items)
                body.append(f"<ul>{items}</ul>")
            elif isinstance(b, Table):
                head = "".join(f"<th>{_inline_html(c)}</th>" for c in b.columns)
                rows = "".join("<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in row)
                               + "</tr>" for row in b.rows)
                cap = f"<caption>{_inline_html(b.caption)}</caption>" if b.caption else ""
                body.append(f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{rows}"
                            "</tbody></table>")
            elif isinstance(b, Figure):
                data = base64.b64encode((folder / b.path).read_bytes()).decode()
                mime = "image/gif" if b.path.endswith(".gif") else "image/png"
                body.append(f'<figure><img style="max-width:{b.width_percent}%" '
                            f'src="data:{mime};base64,{data}" alt="{html.escape(b.caption)}">'
                            f"<figcaption>{_inline_html(b.caption)}</figcaption></figure>")
            elif isinstance(b, Code):
                body.append(f"<pre><code>{html.escape(b.text)}</code></pre>")
            else:
                raise TypeError(f"unknown report block {b!r}")
        return _PAGE.format(title=html.escape(self.title), body="\n".join(body))


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _inline_html(text: str) -> str:
    out, pos = [], 0
    for m in _INLINE.finditer(text):
        out.append(html.escape(text[pos:m.start()]))
        if m.group(1) is not None:
            out.append(f"<code>{html.escape(m.group(1))}</code>")
        else:
            out.append(f"<strong>{html.escape(m.group(2))}</strong>")
        pos = m.end()
    out.append(html.escape(text[pos:]))
    return "".join(out)


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       line-height: 1.45; color: #222; }}
table {{ border-collapse: collapse; margin: 1em 0; font-size: 0.92em; }}
th, td {{ border: 1px solid #bbb; padding: 0.3em 0.6em; text-align: left; }}
th {{ background: #f0f0f0; }}
caption {{ caption-side: top; font-style: italic; text-align: left; padding: 0.3em 0; }}
figure {{ margin: 1.5em 0; }} figcaption {{ font-style: italic; }}
code {{ background: #f4f4f4; padding: 0 0.2em; }} pre {{ background: #f4f4f4; padding: 0.8em; }}
</style></head>
<body>
{body}
</body></html>
"""
