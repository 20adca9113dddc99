"""Results: frozen dataclasses, from one case up to one student, and their JSON round trip.

``StudentResult.to_json`` / ``from_json`` is the ``extra_data`` the kit keeps in each
``result.json``, so that gradebooks, merges and class reports are rebuilt from result files alone.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

from .key import KeyOptions, ResultKey
from .late import LateMark
from .status import Status

__all__ = ["CaseResult", "FunctionResult", "NotebookResult", "StudentResult", "notebook_names", "shown", "points"]


def shown(value: float) -> float:
    """The one rounding policy for points people read (terminal, gradebook, feedback, LMS exports,
    check): two decimals. JSON keeps the unrounded value."""
    return round(value + 0.0, 2) + 0.0


def points(value: float) -> str:
    """Points as text, always with two decimals (``12.50``)."""
    return f"{shown(value):.2f}"


@dataclass(frozen=True)
class CaseResult:
    label: str
    public: bool
    passed: bool
    message: str = ""
    tags: tuple[str, ...] = ()
    inputs: str = ""
    expected: str = ""
    received: str = ""
    error: float | None = None
    unit: str = ""
    #: Name of a recognised misconception, and the hint shown for it.
    diagnosis: str = ""
    hint: str = ""
    #: An error of the student's own code (traceback tail), when the case raised.
    traceback: str = ""
    #: False when the function was never called on this case (timeout, crash, function missing).
    ran: bool = True
    #: Forward kinematics: (joint name, position error in m, rotation error in degrees) per joint.
    joints: tuple[tuple[str, float, float], ...] = ()
    #: A hidden case whose record shows more than its label (``hidden_feedback`` input or full): the message
    #: label mode gives it, all it may say before grades are published ("" otherwise: ``message`` is that).
    label_message: str = ""


def _case_from_json(data: dict) -> CaseResult:
    return CaseResult(**{**data, "tags": tuple(data.get("tags", ())),
                         "joints": tuple(tuple(j) for j in data.get("joints", ()))})


@dataclass(frozen=True)
class FunctionResult:
    name: str
    #: Every point earned, the bonus ones too.
    score: float
    #: Every point the function can earn, the bonus ones too.
    max_score: float
    cases: tuple[CaseResult, ...] = ()
    signature: str = ""
    #: Of ``max_score``, the points above the notebook's maximum (the rubric's ``bonus``), and of ``score``
    #: those earned on them.
    bonus_max: float = 0.0
    bonus_score: float = 0.0

    @property
    def passed(self) -> int:
        return sum(c.passed for c in self.cases)


@dataclass(frozen=True)
class NotebookResult:
    name: str
    status: Status
    #: Every point earned, bonus points too: it may be above ``max_score``.
    score: float
    #: The notebook's maximum, without bonus points.
    max_score: float
    message: str = ""
    functions: tuple[FunctionResult, ...] = ()
    cell_errors: tuple[dict, ...] = ()
    notes: tuple[str, ...] = ()
    seconds: float = 0.0
    #: (function, case label, base64 PNG) pictures for feedback.html; kept out of result.json.
    pictures: tuple[tuple[str, str, str], ...] = ()
    #: The grader's own traceback when status is ``error``; written to grader-error.txt, not result.json.
    grader_error: str = ""
    #: Wall-clock seconds per stage of grading (read and scan, cases, run, judge and pictures).
    stages: dict[str, float] = field(default_factory=dict)

    @property
    def bonus_max(self) -> float:
        """The bonus points the notebook offers above ``max_score``."""
        return sum(f.bonus_max for f in self.functions)

    @property
    def bonus_score(self) -> float:
        """Of ``score``, the bonus points earned."""
        return round(sum(f.bonus_score for f in self.functions), 4)

    def to_json(self, *, transport: bool = False) -> dict:
        """The notebook's record in result.json; see :meth:`StudentResult.to_json`."""
        return _compact(asdict(self), transport)

    @classmethod
    def from_json(cls, nb: dict) -> NotebookResult:
        functions = tuple(FunctionResult(**{**f, "cases": tuple(_case_from_json(c) for c in f["cases"])})
                          for f in nb["functions"])
        return cls(**{**nb, "status": Status(nb["status"]), "functions": functions,
                      "cell_errors": tuple(nb["cell_errors"]), "notes": tuple(nb["notes"]),
                      "stages": dict(nb.get("stages", {})), "pictures": tuple(tuple(p) for p in nb.get("pictures", ()))})


@dataclass(frozen=True)
class StudentResult:
    student: str
    notebooks: tuple[NotebookResult, ...]
    #: What the result file says about the seed: a fingerprint of it, never the seed itself
    #: (written as ``seed`` in the JSON).
    seed_fingerprint: str
    sandbox: str
    submission_hash: str
    grader_version: str
    execution_time: float = 0.0
    extra_notes: tuple[str, ...] = ()
    #: The grading options of the result key as result.json holds them (``key.KeyOptions``; empty for a result
    #: of a student the grader failed on); with the submission hash, seed and grader version they decide
    #: whether a kept result is current.
    options: dict[str, Any] = field(default_factory=dict)
    #: The notebooks submitted after their deadline (``model/late.py``): applied when the gradebook is written,
    #: not part of the result key; the notebooks' own scores stay raw.
    late: tuple[LateMark, ...] = ()

    @property
    def score(self) -> float:
        """The raw total (before any late penalty), unrounded."""
        return round(sum(n.score for n in self.notebooks), 4)

    def deducted(self, notebook: str) -> float:
        """The points the late policy takes from ``notebook``'s raw score (0 when on time)."""
        return sum(m.deducted for m in self.late if m.notebook == notebook)

    def final(self, nb: NotebookResult) -> float:
        """``nb``'s score after the late penalty."""
        return max(0.0, round(nb.score - self.deducted(nb.name), 4))

    @property
    def max_score(self) -> float:
        return sum(n.max_score for n in self.notebooks)

    @property
    def bonus_max(self) -> float:
        return sum(n.bonus_max for n in self.notebooks)

    @property
    def bonus_score(self) -> float:
        """Of ``score``, the bonus points earned."""
        return round(sum(n.bonus_score for n in self.notebooks), 4)

    @property
    def shown_score(self) -> float:
        """The total people read: the sum of the shown (rounded) notebook scores after the late penalty."""
        return shown(sum(shown(self.final(n)) for n in self.notebooks))

    @property
    def raw_shown_score(self) -> float:
        """The total before any late penalty, summed as :attr:`shown_score` is."""
        return shown(sum(shown(n.score) for n in self.notebooks))

    @property
    def status(self) -> Status:
        """``error`` when the grader failed on any notebook; else ``graded`` when every notebook was;
        else the first other status."""
        if any(n.status is Status.ERROR for n in self.notebooks):
            return Status.ERROR
        return next((n.status for n in self.notebooks if n.status is not Status.GRADED), Status.GRADED)

    @property
    def key(self) -> ResultKey:
        """Everything that decides this result besides the kit's inputs: see ``options``."""
        return ResultKey(self.submission_hash, self.seed_fingerprint, KeyOptions.from_json(self.options),
                         self.grader_version)

    def max_scores(self) -> dict[str, float]:
        return {nb.name: nb.max_score for nb in self.notebooks}

    @property
    def statuses(self) -> tuple[Status, ...]:
        """Every status other than ``graded``, in notebook order, once each (``(GRADED,)`` when none)."""
        others = tuple(dict.fromkeys(n.status for n in self.notebooks if n.status is not Status.GRADED))
        return others or (Status.GRADED,)

    def to_json(self, *, transport: bool = False) -> dict:
        """The JSON record; ``transport`` (pictures and grader tracebacks kept) only for handing a
        result between processes."""
        data = asdict(self)
        data["seed"] = data.pop("seed_fingerprint")
        data["notebooks"] = [_compact(nb, transport) for nb in data["notebooks"]]
        return data

    @classmethod
    def from_json(cls, data: dict) -> StudentResult:
        plain = {k: v for k, v in data.items() if k != "seed"}
        return cls(**{**plain, "seed_fingerprint": data["seed"],
                      "notebooks": tuple(NotebookResult.from_json(nb) for nb in data["notebooks"]),
                      "extra_notes": tuple(data.get("extra_notes", ())), "options": dict(data.get("options", {})),
                      "late": tuple(LateMark.from_json(m) for m in data.get("late", ()))})


def _compact(nb: dict, transport: bool) -> dict:
    """A notebook's record (as ``asdict`` makes it) with only what differs from a case's defaults (passed
    cases are most cases); without pictures and grader tracebacks unless for ``transport``."""
    defaults = {f.name: f.default for f in fields(CaseResult)}
    for fn in nb["functions"]:
        fn["cases"] = [{k: v for k, v in case.items() if k in ("label", "passed") or (v != defaults[k]
                        and not (k in ("tags", "joints") and v == ()))} for case in fn["cases"]]
    if not transport:
        nb.pop("pictures")
        nb.pop("grader_error")
    return nb


def notebook_names(results: list[StudentResult]) -> list[str]:
    """Every notebook any of ``results`` has, in course order (file-name order: ``01_...``, ``02_...``)."""
    return sorted({nb.name for r in results for nb in r.notebooks})
