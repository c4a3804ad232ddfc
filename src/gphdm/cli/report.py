"""A self-contained HTML report: headings, paragraphs, tables and figures with their images embedded.

Every PNG is embedded as a ``data:image/png;base64,...`` URI, so ``report.html`` can be mailed or moved
on its own; each figure also names its file (``data-file`` attribute and caption) and links the PDF
beside it when there is one. All text is HTML-escaped; there is no JavaScript and no external resource.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
from pathlib import Path

from gphdm._files import atomic_write_text

__all__ = ["Report", "data_uri"]

_CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; max-width: 60em;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; margin-top: 1.8em; border-bottom: 1px solid #ddd; padding-bottom: 0.2em; }
p.meta { color: #666; font-size: 0.9em; margin-top: 0; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.7em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
thead th { background: #f3f3f3; }
figure { margin: 1.2em 0 1.8em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: 0.93em; color: #333; margin-top: 0.4em; }
figcaption code, p code, td code { font-size: 0.95em; background: #f6f6f6; padding: 0 0.2em; }
.note { color: #666; font-size: 0.88em; }
"""


def data_uri(path) -> str:
    """The file at ``path`` as a base64 ``data:`` URI (PNG, SVG, JPEG or generic bytes)."""
    path = Path(path)
    mime = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg",
            ".jpeg": "image/jpeg"}.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _esc(text) -> str:
    return html.escape(str(text), quote=True)


class Report:
    """Build an HTML page piece by piece, then :meth:`write` it (atomically).

    Text given to :meth:`paragraph` may contain ``code`` spans written as ```...``` (backticks); all
    other markup is escaped.
    """

    def __init__(self, title: str, subtitle: str | None = None):
        self.title = str(title)
        self.subtitle = subtitle
        self._parts: list[str] = []
        self.figures: list[str] = []  # file names of the embedded figures, in order

    # -- pieces ------------------------------------------------------------------------------------
    def heading(self, text: str, anchor: str | None = None) -> None:
        aid = f' id="{_esc(anchor)}"' if anchor else ""
        self._parts.append(f"<h2{aid}>{_esc(text)}</h2>")

    def paragraph(self, text: str, cls: str | None = None) -> None:
        c = f' class="{_esc(cls)}"' if cls else ""
        self._parts.append(f"<p{c}>{_inline(text)}</p>")

    def table(self, header, rows, caption: str | None = None) -> None:
        out = ["<table>"]
        if caption:
            out.append(f"<caption class=\"note\">{_inline(caption)}</caption>")
        out.append("<thead><tr>" + "".join(f"<th>{_inline(h)}</th>" for h in header) + "</tr></thead><tbody>")
        for row in rows:
            out.append("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>")
        out.append("</tbody></table>")
        self._parts.append("\n".join(out))

    def figure(self, image, caption: str, text: str | None = None, pdf=None, anchor: str | None = None) -> None:
        """Embed the PNG ``image``; ``caption`` names it, ``text`` (a paragraph) explains what it shows."""
        image = Path(image)
        name = image.name
        aid = f' id="{_esc(anchor)}"' if anchor else ""
        link = ""
        if pdf is not None and Path(pdf).exists():
            link = f' (<a href="{_esc(Path(pdf).name)}">PDF</a>)'
        body = f" {_inline(text)}" if text else ""
        caption = str(caption).rstrip(". ")
        part = [f'<figure{aid} data-file="{_esc(name)}">',
                f'<img src="{data_uri(image)}" alt="{_esc(caption)} ({_esc(name)})">',
                f"<figcaption><b>{_inline(caption)}</b> <code>{_esc(name)}</code>{link}.{body}</figcaption>",
                "</figure>"]
        self._parts.append("\n".join(part))
        self.figures.append(name)

    def raw(self, fragment: str) -> None:
        """Append an HTML fragment as it is (the caller escapes)."""
        self._parts.append(fragment)

    # -- output ------------------------------------------------------------------------------------
    def html(self) -> str:
        stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
        sub = f'<p class="meta">{_inline(self.subtitle)} &middot; {stamp}</p>' if self.subtitle else \
            f'<p class="meta">{stamp}</p>'
        body = "\n".join(self._parts)
        return (f"<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
                f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
                f"<title>{_esc(self.title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
                f"<h1>{_esc(self.title)}</h1>\n{sub}\n{body}\n</body>\n</html>\n")

    def write(self, path) -> Path:
        """Write the page to ``path`` atomically."""
        return atomic_write_text(path, self.html())


def _inline(text) -> str:
    """Escape ``text``; turn `code` spans into <code> elements."""
    parts = str(text).split("`")
    out = []
    for i, p in enumerate(parts):
        out.append(f"<code>{_esc(p)}</code>" if i % 2 else _esc(p))
    if len(parts) % 2 == 0:  # unbalanced backtick: keep it literal
        out = [_esc(str(text))]
    return "".join(out)
