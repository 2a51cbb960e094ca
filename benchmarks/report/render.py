"""A report's content, rendered twice: as markdown (``report.md``) and as one self-contained HTML page
(``report.html``, its figures embedded as base64 PNGs). ``contents`` fills a ``Document``; the two
renderers only lay it out, so both files always say the same."""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass, field
from pathlib import Path

from .tables import Table


@dataclass(frozen=True)
class Section:
    """A titled table with its explanatory note (printed even when empty)."""

    title: str
    table: Table
    note: str


@dataclass(frozen=True)
class Document:
    """What a report says, in order: title, an optional banner, the notes under the title, the table
    sections, the lists of findings (title -> sentences; an empty list is left out), closing notes and
    the figures (their files and captions)."""

    title: str
    banner: str = ""
    notes: list[str] = field(default_factory=list)
    sections: list[Section] = field(default_factory=list)
    lists: list[tuple[str, list[str]]] = field(default_factory=list)
    closing: list[str] = field(default_factory=list)
    figures: list[tuple[Path, str]] = field(default_factory=list)


def _cell(text: str) -> str:
    """A table cell's text in markdown: a ``|`` escaped, a line break a space (a cell name may hold either)."""
    return str(text).replace("|", "\\|").replace("\r", " ").replace("\n", " ")


def markdown_table(table: Table) -> str:
    header, body = table
    lines = ["| " + " | ".join(map(_cell, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(_cell, row)) + " |" for row in body]
    return "\n".join(lines)


def html_table(table: Table) -> str:
    header, body = table
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in body)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>"


def markdown(doc: Document) -> str:
    """The document as markdown; figures are linked from ``figures/`` beside the file."""
    md = [f"# {doc.title}", ""]
    if doc.banner:
        md += [f"> **{doc.banner}**", ""]
    md += [line for note in doc.notes if note for line in (note, "")]
    for section in doc.sections:
        md += [f"## {section.title}", "", section.note, "", markdown_table(section.table), ""]
    for title, items in doc.lists:
        if items:
            md += [f"## {title}", ""] + [f"- {item}" for item in items] + [""]
    md += [line for note in doc.closing for line in (note, "")]
    md += ["## Figures", ""]
    for path, caption in doc.figures:
        md += [f"![{caption}](figures/{path.name})", "", f"*{caption}*", ""]
    return "\n".join(md)


STYLE = (
    "body{font-family:sans-serif;max-width:1200px;margin:auto}table{border-collapse:collapse;font-size:12px}"
    "td,th{border:1px solid #ccc;padding:3px 6px}img{max-width:100%}"
)


def html_page(doc: Document, page_title: str) -> str:
    """The document as one HTML page, the figures' PNGs read and embedded."""
    parts = [f"<h1>{html.escape(doc.title)}</h1>"]
    if doc.banner:
        parts.append(f"<p><strong>{html.escape(doc.banner)}</strong></p>")
    parts += [f"<p>{html.escape(note)}</p>" for note in doc.notes if note]
    for section in doc.sections:
        parts += [
            f"<h2>{html.escape(section.title)}</h2>",
            f"<p>{html.escape(section.note)}</p>",
            html_table(section.table),
        ]
    for title, items in doc.lists:
        if items:
            parts += [
                f"<h2>{html.escape(title)}</h2>",
                "<ul>" + "".join(f"<li>{html.escape(item)}</li>" for item in items) + "</ul>",
            ]
    parts += [f"<p>{html.escape(note)}</p>" for note in doc.closing]
    parts.append("<h2>Figures</h2>")
    for path, caption in doc.figures:
        data = base64.b64encode(path.read_bytes()).decode()
        parts.append(
            f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(caption)}'>"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(page_title)}"
        f"</title><style>{STYLE}</style></head><body>{''.join(parts)}</body></html>"
    )
