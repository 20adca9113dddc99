"""Stage 5: the files people read: result.json, feedback.md / .html per student, gradebook.csv.

Every file is written atomically: its text goes to a staging folder beside the output folder
(never inside it), then is renamed into place, so the output folder never holds a partly written file.
"""
from __future__ import annotations

import csv
import html
import io
import json
import os
import tempfile
from pathlib import Path

from .results import CaseResult, FunctionResult, NotebookResult, StudentResult, notebook_names

__all__ = ["Writer", "gradescope_json", "grader_error_text", "feedback_markdown", "feedback_html", "gradebook_csv",
           "summary_table", "read_result", "MAX_FAILURES_SHOWN"]

MAX_FAILURES_SHOWN = 3


class Writer:
    """Atomic writes below one output folder."""

    def __init__(self, out: Path) -> None:
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        self.staging = out.parent / f".{out.name}.staging"
        try:
            self.staging.mkdir(exist_ok=True)
        except OSError:  # parent not writable: fall back to a hidden folder inside
            self.staging = out / ".staging"
            self.staging.mkdir(exist_ok=True)
        for leftover in self.staging.glob("*.tmp"):  # from a run that was killed mid-write
            leftover.unlink(missing_ok=True)

    def write(self, relative: str, text: str) -> Path:
        target = self.out / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.staging, suffix=".tmp")
        try:
            os.fchmod(fd, 0o644)
            # a lone surrogate that slipped through must not lose the file: it is written escaped
            with os.fdopen(fd, "w", encoding="utf-8", errors="backslashreplace", newline="") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            Path(tmp).replace(target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return target

    def write_student(self, result: StudentResult, *, feedback: bool = True) -> None:
        """result.json last: its presence marks the student's files as complete. grader-error.txt holds
        the grader's tracebacks when it failed on the student, and is removed when it no longer did.
        Without ``feedback`` (the feedback pages themselves failed) older pages are removed, not kept."""
        errors = grader_error_text(result)
        if errors:
            self.write(f"{result.student}/grader-error.txt", errors)
        else:
            (self.out / result.student / "grader-error.txt").unlink(missing_ok=True)
        if feedback:
            self.write(f"{result.student}/feedback.md", feedback_markdown(result))
            pictures = {f"{nb.name}:{name}": png for nb in result.notebooks for name, png in nb.pictures}
            self.write(f"{result.student}/feedback.html", feedback_html(result, pictures))
        else:
            for name in ("feedback.md", "feedback.html"):
                (self.out / result.student / name).unlink(missing_ok=True)
        self.write(f"{result.student}/result.json", json.dumps(gradescope_json(result), indent=1, sort_keys=True) + "\n")


def grader_error_text(result: StudentResult) -> str:
    """The grader's tracebacks for the notebooks it failed on (empty when it failed on none)."""
    parts = [f"== {nb.name}: the grader failed ==\n{nb.grader_error}" for nb in result.notebooks if nb.grader_error]
    return "\n".join(parts)


def read_result(path: Path) -> StudentResult:
    """A StudentResult back from a result.json written by :func:`gradescope_json`."""
    data = json.loads(path.read_text(encoding="utf-8"))
    return StudentResult.from_json(data["extra_data"]["kinegrade"])


def _points(value: float) -> str:
    """Points for people: at most two decimals."""
    return f"{value:.2f}".rstrip("0").rstrip(".")


def _cell_error_text(err: dict) -> str:
    text = f"Cell {err['cell']} raised {err['ename']}"
    if err["ename"] == "AssertionError":
        return text + (f" (a check failed: {err['evalue']})" if err["evalue"] else " (a check failed)")
    return text + (f": {err['evalue']}" if err["evalue"] else "")


def _function_summary(fn: FunctionResult) -> str:
    if not fn.cases:
        return "not tested"
    public = sum(c.public for c in fn.cases)
    return f"{fn.passed}/{len(fn.cases)} cases passed ({public} public, {len(fn.cases) - public} hidden)"


def _first_failure(fn: FunctionResult) -> str:
    failed = [c for c in fn.cases if not c.passed and c.ran]
    lines = _not_run(fn)
    if failed:
        c = failed[0]
        lines.insert(0, f"First failing case: {c.label}: {c.message}" + (f"\nHint: {c.hint}" if c.hint else ""))
    return "\n".join(lines)


def _not_run(fn: FunctionResult) -> list[str]:
    """Cases never run, as counts only: their labels, inputs and expected values stay out of feedback."""
    lines = []
    for reason in dict.fromkeys(c.message for c in fn.cases if not c.ran):
        group = [c for c in fn.cases if not c.ran and c.message == reason]
        public, hidden = sum(c.public for c in group), sum(not c.public for c in group)
        counts = " and ".join(f"{n} {kind} case{'s' if n != 1 else ''}" for n, kind in ((public, "public"),
                                                                                      (hidden, "hidden")) if n)
        lines.append(f"{counts} not run: {reason.removeprefix('not tested: ')}")
    return lines


def _hidden_detail(fn: FunctionResult) -> str:
    """The inputs (and expected values) of failed hidden cases, where the rubric's hidden_feedback keeps them."""
    out = []
    for c in fn.cases:
        if not c.public and not c.passed and c.inputs:
            out.append(f"{c.label}: {c.message}\nInput:\n{c.inputs}\nReceived:\n{c.received}"
                       + (f"\nExpected:\n{c.expected}" if c.expected else ""))
    return "\n\n".join(out)


def gradescope_json(result: StudentResult) -> dict:
    """Gradescope's results.json schema, with the kit's fields under ``extra_data``."""
    tests = []
    for nb in result.notebooks:
        for fn in nb.functions:
            output = _function_summary(fn) if fn.cases else (nb.message or "not tested")
            failure = _first_failure(fn)
            tests.append({
                "name": f"{nb.name}:{fn.name}", "score": fn.score, "max_score": fn.max_score,
                "status": "passed" if fn.cases and fn.passed == len(fn.cases) else "failed",
                "output": output + (f"\n{failure}" if failure else ""),
                "tags": [nb.name, fn.name], "visibility": "visible",
            })
            detail = _hidden_detail(fn)
            if detail:  # only when the rubric's hidden_feedback keeps inputs: shown once grades are published
                tests.append({"name": f"{nb.name}:{fn.name} (hidden cases)", "score": 0.0, "max_score": 0.0,
                              "output": detail, "tags": [nb.name, fn.name, "hidden"],
                              "visibility": "after_published"})
    lines = [f"{nb.name}: {_points(nb.score)} / {_points(nb.max_score)} ({nb.status})" + (f": {nb.message}" if nb.message else "")
             for nb in result.notebooks]
    return {
        "score": result.score,
        "execution_time": result.execution_time,
        "output": "\n".join(lines),
        "tests": tests,
        "extra_data": {
            "student": result.student, "max_score": result.max_score, "seed": result.seed_fingerprint,
            "sandbox": result.sandbox, "submission_hash": result.submission_hash,
            "grader_version": result.grader_version, "result_key": result.key,
            "notebooks": {nb.name: {"score": nb.score, "max_score": nb.max_score, "status": nb.status,
                                    "message": nb.message} for nb in result.notebooks},
            "kinegrade": result.to_json(),
        },
    }


def _kind(case: CaseResult) -> str:
    return "public" if case.public else "hidden"


def _shown(case: CaseResult) -> list[tuple[str, str]]:
    """The blocks a failed case shows: a hidden case's input and expected value only if its record has them."""
    blocks = [("Input", case.inputs), ("Expected", case.expected), ("Received", case.received),
              ("Traceback (last lines)", case.traceback)]
    return [(title, text) for title, text in blocks if text]


def _indent(text: str, prefix: str = "    ") -> str:
    return "\n".join(prefix + line for line in text.splitlines())


def feedback_markdown(result: StudentResult) -> str:
    """Readable feedback: per notebook and function the points, what was tested, and what went wrong."""
    out = [f"# Feedback for {result.student}", "",
           f"**Total: {_points(result.score)} / {_points(result.max_score)}**", ""]
    out += [f"- {note}" for note in result.extra_notes]
    for nb in result.notebooks:
        out += ["", f"## {nb.name}: {_points(nb.score)} / {_points(nb.max_score)} ({nb.status})", ""]
        if nb.message:
            out += [nb.message, ""]
        out += [f"- Note: {note}" for note in nb.notes]
        for err in nb.cell_errors:
            out += [f"- {_cell_error_text(err)}"]
        if nb.functions:
            out += ["", "| function | points | cases |", "|---|---:|---|"]
            out += [f"| `{fn.name}` | {_points(fn.score)} / {_points(fn.max_score)} | {_function_summary(fn)} |"
                    for fn in nb.functions]
        for fn in nb.functions:
            failed = [c for c in fn.cases if not c.passed]
            if not failed:
                continue
            out += ["", f"### `{fn.signature or fn.name}`: {_points(fn.score)} / {_points(fn.max_score)}", "",
                    f"{_function_summary(fn)}."]
            if len({c.message for c in failed}) == 1 and failed[0].message.startswith("not implemented"):
                out += ["", f"- {failed[0].message}."]
                continue
            ran = [c for c in failed if c.ran]
            for case in ran[:MAX_FAILURES_SHOWN]:
                out += ["", f"- **{case.label}** ({_kind(case)}): {case.message}"]
                if case.hint:
                    out += [f"  - Hint: {case.hint}"]
                for title, text in _shown(case):
                    out += ["", f"  {title}:", "", "  ```", _indent(text.rstrip(), "  "), "  ```"]
            if len(ran) > MAX_FAILURES_SHOWN:
                out += ["", f"- ... and {len(ran) - MAX_FAILURES_SHOWN} more failing cases."]
            out += ["", *(f"- {line}." for line in _not_run(fn))] if _not_run(fn) else []
    return "\n".join(out) + "\n"


_CSS = """body{font-family:system-ui,sans-serif;max-width:60rem;margin:2rem auto;padding:0 1rem;color:#222}
table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:.25rem .6rem}pre{background:#f5f5f5;padding:.5rem;
overflow-x:auto}.passed{color:#1a7f37}.failed{color:#c62828}.hint{background:#fff8e1;padding:.3rem .6rem;
border-left:4px solid #f9a825}.status{font-weight:bold}img{max-width:100%}"""


def _h(text: object) -> str:
    return html.escape(str(text))


def _notebook_html(nb: NotebookResult, pictures: dict[str, str]) -> list[str]:
    out = [f"<h2>{_h(nb.name)}: {_points(nb.score)} / {_points(nb.max_score)} <span class='status'>({_h(nb.status)})</span></h2>"]
    if nb.message:
        out.append(f"<p>{_h(nb.message)}</p>")
    items = [f"<li>Note: {_h(n)}</li>" for n in nb.notes]
    items += [f"<li>{_h(_cell_error_text(e))}</li>" for e in nb.cell_errors]
    if items:
        out.append("<ul>" + "".join(items) + "</ul>")
    if nb.functions:
        out.append("<table><tr><th>function</th><th>points</th><th>cases</th></tr>")
        for fn in nb.functions:
            cls = "passed" if fn.cases and fn.passed == len(fn.cases) else "failed"
            out.append(f"<tr><td><code>{_h(fn.name)}</code></td>"
                       f"<td class='{cls}'>{_points(fn.score)} / {_points(fn.max_score)}</td>"
                       f"<td>{_h(_function_summary(fn))}</td></tr>")
        out.append("</table>")
    for fn in nb.functions:
        failed = [c for c in fn.cases if not c.passed]
        if not failed:
            continue
        out.append(f"<h3><code>{_h(fn.signature or fn.name)}</code>: {_points(fn.score)} / {_points(fn.max_score)}</h3>")
        if failed[0].message.startswith("not implemented") and len({c.message for c in failed}) == 1:
            out.append(f"<p class='failed'>{_h(failed[0].message)}.</p>")
            continue
        ran = [c for c in failed if c.ran]
        for case in ran[:MAX_FAILURES_SHOWN]:
            out.append(f"<p class='failed'><b>{_h(case.label)}</b> ({_h(_kind(case))}): {_h(case.message)}</p>")
            if case.hint:
                out.append(f"<p class='hint'>Hint: {_h(case.hint)}</p>")
            out += [f"<p>{_h(title)}</p><pre>{_h(text)}</pre>" for title, text in _shown(case)]
        picture = pictures.get(f"{nb.name}:{fn.name}")
        if picture:
            out.append(f"<img alt='{_h(fn.name)}: expected and received' src='data:image/png;base64,{picture}'>")
        if len(ran) > MAX_FAILURES_SHOWN:
            out.append(f"<p>... and {len(ran) - MAX_FAILURES_SHOWN} more failing cases.</p>")
        out += [f"<p>{_h(line)}.</p>" for line in _not_run(fn)]
    return out


def feedback_html(result: StudentResult, pictures: dict[str, str] | None = None) -> str:
    """A self-contained page (no network needed): the same content as the Markdown, plus pictures."""
    pictures = pictures or {}
    out = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'>",
           f"<title>Feedback for {_h(result.student)}</title><style>{_CSS}</style></head><body>",
           f"<h1>Feedback for {_h(result.student)}</h1>",
           f"<p class='status'>Total: {_points(result.score)} / {_points(result.max_score)}</p>"]
    if result.extra_notes:
        out.append("<ul>" + "".join(f"<li>{_h(n)}</li>" for n in result.extra_notes) + "</ul>")
    for nb in result.notebooks:
        out += _notebook_html(nb, pictures)
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def gradebook_csv(results: list[StudentResult]) -> str:
    """One row per student: student, one column per notebook (every notebook of ``results``), total,
    max_total, status."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    notebooks = notebook_names(results)
    writer.writerow(["student", *notebooks, "total", "max_total", "status"])
    for result in sorted(results, key=lambda r: r.student):
        scores = {nb.name: nb.score for nb in result.notebooks}
        writer.writerow([result.student, *(f"{scores[n]:g}" if n in scores else "" for n in notebooks),
                         f"{_points(result.score)}", f"{_points(result.max_score)}", result.status])
    return buffer.getvalue()


def summary_table(results: list[StudentResult]) -> str:
    """A plain-text table for the terminal."""
    notebooks = notebook_names(results)
    headers = ["student", *notebooks, "total", "status"]
    rows = []
    for r in sorted(results, key=lambda r: r.student):
        scores = {nb.name: f"{_points(nb.score)}/{_points(nb.max_score)}" for nb in r.notebooks}
        rows.append([r.student, *(scores.get(n, "-") for n in notebooks), f"{r.score:g}/{r.max_score:g}", r.status])
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(headers, widths)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]
    return "\n".join(lines)
