"""Report sections, their rows, and the Markdown writer.

A section is what one paper table or figure contributes: rows (paper versus
ours), figures and notes. A row cannot carry a verdict of its own: it carries
the paper's number or claim, ours, and a criterion made of numbers (ours, the
reference, the tolerance or bound), and its verdict is computed from them:

* **reproduces**: the criterion holds (ours agrees within the stated tolerance,
  or a claim of ours holds by its measured criterion);
* **differs**: it does not, and the row says why in one sentence, with the
  section of docs/theory.md that shows it (an erratum, a better method, a
  different protocol);
* **fails**: it does not, and no reason is known.

Later reproductions add sections; the writer does not change.
"""

from __future__ import annotations

import io
import json
import numbers
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure


class Verdict(str, Enum):
    REPRODUCES = "reproduces"
    DIFFERS = "differs"
    FAILS = "fails"


def _number(name: str, value) -> float:
    # a bool is an int to Python: refuse it, so that no criterion is a constant True/False
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} = {value!r}: a criterion compares numbers (not a bool)")
    return float(value)


def _fmt(v: float) -> str:
    return f"{v:.4g}"


@dataclass(frozen=True)
class Within:
    """|ours - reference| <= tolerance, in ``unit``."""

    ours: float
    reference: float
    tolerance: float
    unit: str = ""

    def __post_init__(self) -> None:
        for name in ("ours", "reference", "tolerance"):
            object.__setattr__(self, name, _number(name, getattr(self, name)))
        if not self.tolerance >= 0:
            raise ValueError(f"tolerance = {self.tolerance!r}: must be >= 0")

    def holds(self) -> bool:
        return abs(self.ours - self.reference) <= self.tolerance

    @property
    def text(self) -> str:
        return f"|{_fmt(self.ours)} - {_fmt(self.reference)}| <= {_fmt(self.tolerance)} {self.unit}".rstrip()

    def as_dict(self) -> dict:
        return {"kind": "within", "ours": self.ours, "reference": self.reference,
                "tolerance": self.tolerance, "unit": self.unit}


OPERATORS = {"<": lambda a, b: a < b, "<=": lambda a, b: a <= b,
             ">": lambda a, b: a > b, ">=": lambda a, b: a >= b}


@dataclass(frozen=True)
class Bound:
    """ours ``sense`` bound, e.g. peak yaw rate < 1 rad/s."""

    ours: float
    sense: str
    bound: float
    unit: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "ours", _number("ours", self.ours))
        object.__setattr__(self, "bound", _number("bound", self.bound))
        if self.sense not in OPERATORS:
            raise ValueError(f"sense = {self.sense!r}: must be one of {sorted(OPERATORS)}")

    def holds(self) -> bool:
        return bool(OPERATORS[self.sense](self.ours, self.bound))

    @property
    def text(self) -> str:
        return f"{_fmt(self.ours)} {self.sense} {_fmt(self.bound)} {self.unit}".rstrip()

    def as_dict(self) -> dict:
        return {"kind": "bound", "ours": self.ours, "sense": self.sense, "bound": self.bound,
                "unit": self.unit}


@dataclass(frozen=True)
class Between:
    """low <= ours <= high."""

    ours: float
    low: float
    high: float
    unit: str = ""

    def __post_init__(self) -> None:
        for name in ("ours", "low", "high"):
            object.__setattr__(self, name, _number(name, getattr(self, name)))

    def holds(self) -> bool:
        return self.low <= self.ours <= self.high

    @property
    def text(self) -> str:
        return f"{_fmt(self.low)} <= {_fmt(self.ours)} <= {_fmt(self.high)} {self.unit}".rstrip()

    def as_dict(self) -> dict:
        return {"kind": "between", "ours": self.ours, "low": self.low, "high": self.high, "unit": self.unit}


@dataclass(frozen=True)
class AllOf:
    """Every part holds."""

    parts: tuple

    def __post_init__(self) -> None:
        object.__setattr__(self, "parts", tuple(self.parts))
        if not self.parts or not all(isinstance(p, CRITERIA) for p in self.parts):
            raise TypeError(f"parts = {self.parts!r}: one or more Within, Bound, Between or AllOf")

    def holds(self) -> bool:
        return all(p.holds() for p in self.parts)

    @property
    def text(self) -> str:
        return " and ".join(p.text for p in self.parts)

    def as_dict(self) -> dict:
        return {"kind": "all", "parts": [p.as_dict() for p in self.parts]}


CRITERIA = (Within, Bound, Between, AllOf)

THEORY = "docs/theory.md"


@dataclass(frozen=True)
class Difference:
    """Why ours differs from the thesis, in one sentence, and where docs/theory.md shows it."""

    reason: str
    theory_section: str  # a heading of docs/theory.md

    def __post_init__(self) -> None:
        if not self.reason.strip() or not self.theory_section.strip():
            raise ValueError("a difference needs a reason and a docs/theory.md section")


@dataclass(frozen=True)
class Row:
    """One paper-versus-ours row: where, what, the paper's number or claim ("-": a claim of
    ours), our number, the criterion that judges it; the verdict is computed."""

    source: str
    quantity: str
    paper: str
    ours: str
    criterion: Within | Bound | Between | AllOf
    difference: Difference | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.criterion, CRITERIA):
            raise TypeError(f"criterion = {self.criterion!r}: must be Within, Bound, Between or AllOf")
        if self.difference is not None and self.paper == "-":
            raise ValueError(f"{self.quantity}: a claim of ours cannot differ from the thesis, only fail")

    @property
    def verdict(self) -> Verdict:
        if self.criterion.holds():
            return Verdict.REPRODUCES
        return Verdict.DIFFERS if self.difference is not None else Verdict.FAILS

    @property
    def verdict_text(self) -> str:
        v = self.verdict
        if v is Verdict.DIFFERS:
            return f"differs: {self.difference.reason} ({THEORY}, \"{self.difference.theory_section}\")"
        return v.value

    def as_dict(self) -> dict:
        return {"source": self.source, "quantity": self.quantity, "paper": self.paper, "ours": self.ours,
                "criterion": self.criterion.as_dict(), "criterion_text": self.criterion.text,
                "verdict": self.verdict.value,
                "difference": None if self.difference is None else
                {"reason": self.difference.reason, "theory_section": self.difference.theory_section}}


FIGURE_DPI = 120  # the report's figures, pixels per inch


@dataclass(frozen=True)
class Section:
    title: str
    rows: list[Row]
    figures: dict[str, Figure] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    data: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # file name -> named arrays (.npz)
    captions: dict[str, str] = field(default_factory=dict)  # figure file -> what its curves show
    png: dict[str, bytes] = field(default_factory=dict)  # figure file -> the figure drawn (render())

    def render(self) -> "Section":
        """Draw every figure not drawn yet to its PNG (``png``), where the section was made:
        ``ropod reproduce`` draws each section's figures while the others compute."""
        for name, fig in self.figures.items():
            if name not in self.png:
                buffer = io.BytesIO()
                fig.savefig(buffer, format="png", dpi=FIGURE_DPI)
                self.png[name] = buffer.getvalue()
        return self


def counts(sections: list[Section]) -> dict[Verdict, int]:
    out = {v: 0 for v in Verdict}
    for s in sections:
        for r in s.rows:
            out[r.verdict] += 1
    return out


def headline(sections: list[Section]) -> str:
    """ "31 reproduce, 4 differ, 0 fail" """
    c = counts(sections)
    return (f"{c[Verdict.REPRODUCES]} reproduce, {c[Verdict.DIFFERS]} differ, {c[Verdict.FAILS]} fail")


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _md_table(rows: list[Row]) -> list[str]:
    lines = ["| source | quantity | paper | ours | criterion | verdict |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append("| " + " | ".join(_cell(t) for t in (r.source, r.quantity, r.paper, r.ours,
                                                             r.criterion.text, r.verdict_text)) + " |")
    return lines


def plotted(fig: Figure) -> dict[str, np.ndarray]:
    """Every line of ``fig`` as arrays: ``axes{i} line{j} x`` / ``... y`` (axes in figure order)."""
    out = {}
    for i, ax in enumerate(fig.axes):
        for j, line in enumerate(ax.get_lines()):
            out[f"axes{i} line{j} x"] = np.asarray(line.get_xdata(), dtype=float)
            out[f"axes{i} line{j} y"] = np.asarray(line.get_ydata(), dtype=float)
    return out


def figure_data(section: Section) -> dict[str, dict[str, np.ndarray]]:
    """The .npz files of a section: its named arrays, and beside each figure every line it plots."""
    data = {name: dict(arrays) for name, arrays in section.data.items()}
    for name, fig in section.figures.items():
        data.setdefault(name.rsplit(".", 1)[0] + ".npz", {}).update(plotted(fig))
    return data


def write_report(sections: list[Section], out_dir: Path, title: str = "ropod reproduction report") -> Path:
    """Write ``report.md``, ``report.json`` (every row with its numbers), every figure as PNG
    and its data as .npz into ``out_dir``; return the report path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = [f"# {title}", "", f"{headline(sections)}.", ""]
    for s in sections:
        lines += [f"## {s.title}", ""] + _md_table(s.rows) + [""]
        s.render()
        for name in s.figures:
            (out_dir / name).write_bytes(s.png[name])
            lines += [f"![{name}]({name})", ""]
            if name in s.captions:
                lines += [f"*{s.captions[name]}*", ""]
        for name, arrays in figure_data(s).items():
            np.savez_compressed(out_dir / name, **arrays)
            lines += [f"data: [{name}]({name}) ({', '.join(arrays)})", ""]
        lines += [f"- {n}" for n in s.notes] + [""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    summary = {"headline": headline(sections), "counts": {v.value: n for v, n in counts(sections).items()},
               "sections": [{"title": s.title, "rows": [r.as_dict() for r in s.rows]} for s in sections]}
    (out_dir / "report.json").write_text(json.dumps(summary, indent=1))
    return path


