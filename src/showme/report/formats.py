"""Rendering :class:`~showme.report.tables.Table` objects as Markdown, LaTeX, CSV and HTML."""

from __future__ import annotations

import csv
import html
import io

from showme.report.tables import Table

FORMATS = ("md", "latex", "csv", "html")


def cell_text(v, digits: int = 2) -> str:
    """A table cell: ``-`` for missing, floats with ``digits`` decimals (one for %), text as is."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _digits(column: str) -> int:
    return 1 if "(%)" in column else 2


def _texts(t: Table) -> list[list[str]]:
    return [[cell_text(v, _digits(c)) for v, c in zip(row, t.columns)] for row in t.rows]


def to_markdown(t: Table) -> str:
    lines = [f"### {t.title}", "", "| " + " | ".join(t.columns) + " |", "|" + "---|" * len(t.columns)]
    lines += ["| " + " | ".join(x.replace("|", "\\|") for x in row) + " |" for row in _texts(t)]
    if not t.rows:
        lines.append("| " + " | ".join(["(none)"] + [""] * (len(t.columns) - 1)) + " |")
    lines += [""] + [f"*{n}*" for n in t.notes]
    return "\n".join(lines) + "\n"


_LATEX_ESCAPES = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                  "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
                  "°": r"$^\circ$", "†": r"$^\dagger$", "±": r"$\pm$"}


def latex_escape(text: str) -> str:
    return "".join(_LATEX_ESCAPES.get(ch, ch) for ch in text)


def to_latex(t: Table) -> str:
    spec = "l" * min(2, len(t.columns)) + "r" * max(0, len(t.columns) - 2)
    lines = [r"\begin{table}[t]", r"\centering", r"\small", rf"\begin{{tabular}}{{{spec}}}", r"\toprule",
             " & ".join(latex_escape(c) for c in t.columns) + r" \\", r"\midrule"]
    lines += [" & ".join(latex_escape(x) for x in row) + r" \\" for row in _texts(t)]
    lines += [r"\bottomrule", r"\end{tabular}", rf"\caption{{{latex_escape(t.title)}. "
              + latex_escape(" ".join(t.notes)) + "}", rf"\label{{tab:{t.key}}}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def to_csv(t: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(t.columns)
    for row in t.rows:
        w.writerow(["" if v is None else (f"{v:.6g}" if isinstance(v, float) else v) for v in row])
    return buf.getvalue()


def to_html(t: Table) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in t.columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(x)}</td>" for x in row) + "</tr>" for row in _texts(t))
    if not t.rows:
        body = f'<tr><td colspan="{len(t.columns)}">(none)</td></tr>'
    notes = "".join(f'<p class="note">{html.escape(n)}</p>' for n in t.notes)
    return (f'<section class="table" id="{html.escape(t.key)}"><h3>{html.escape(t.title)}</h3>'
            f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{notes}</section>")
