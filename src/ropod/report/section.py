"""Report sections and the Markdown writer.

A section is what one paper table or figure contributes: checked rows
(paper versus ours), figures and notes. Later reproductions add sections;
the writer does not change.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure


@dataclass(frozen=True)
class Check:
    """One paper-versus-ours row: where, what, the paper's claim, our number, verdict."""

    source: str
    quantity: str
    paper: str
    ours: str
    passed: bool

    def as_dict(self) -> dict:
        return {"source": self.source, "quantity": self.quantity, "paper": self.paper,
                "ours": self.ours, "passed": self.passed}


@dataclass(frozen=True)
class Section:
    title: str
    checks: list[Check]
    figures: dict[str, Figure] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    data: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # file name -> named arrays (.npz)


def _md_table(checks: list[Check]) -> list[str]:
    lines = ["| source | quantity | paper | ours | check |", "|---|---|---|---|---|"]
    for c in checks:
        lines.append(f"| {c.source} | {c.quantity} | {c.paper} | {c.ours} | "
                     f"{'PASS' if c.passed else 'FAIL'} |")
    return lines


def write_report(sections: list[Section], out_dir: Path, title: str = "ropod reproduction report") -> Path:
    """Write ``report.md`` and every figure as PNG into ``out_dir``; return the report path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    passed = sum(c.passed for s in sections for c in s.checks)
    total = sum(len(s.checks) for s in sections)
    lines = [f"# {title}", "", f"{passed} of {total} checks pass.", ""]
    for s in sections:
        lines += [f"## {s.title}", ""] + _md_table(s.checks) + [""]
        for name, fig in s.figures.items():
            fig.savefig(out_dir / name, dpi=120)
            lines += [f"![{name}]({name})", ""]
        for name, arrays in s.data.items():
            np.savez_compressed(out_dir / name, **arrays)
            lines += [f"data: [{name}]({name}) ({', '.join(arrays)})", ""]
        lines += [f"- {n}" for n in s.notes] + [""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path
