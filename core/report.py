"""The render report: which stages ran, which were left out and why, and how long each took."""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field


@dataclass
class Stage:
    name: str
    ran: bool
    seconds: float = 0.0
    detail: str = ""


@dataclass
class RenderReport:
    stages: list = field(default_factory=list)
    counters: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @contextmanager
    def stage(self, name: str, detail: str = ""):
        entry = Stage(name, True, 0.0, detail)
        start = time.perf_counter()
        try:
            yield entry
        finally:
            entry.seconds = time.perf_counter() - start
            self.stages.append(entry)

    def skip(self, name: str, why: str) -> None:
        self.stages.append(Stage(name, False, 0.0, why))

    def mark(self, name: str, detail: str = "") -> None:
        """A stage that runs inside another one (no time of its own)."""
        self.stages.append(Stage(name, True, 0.0, detail))

    def ran(self, name: str) -> bool:
        return any(s.name == name and s.ran for s in self.stages)

    def skipped(self, name: str) -> bool:
        return any(s.name == name and not s.ran for s in self.stages)

    def seconds(self, name: str) -> float:
        return sum(s.seconds for s in self.stages if s.name == name)

    @property
    def total_seconds(self) -> float:
        return sum(s.seconds for s in self.stages)

    def __str__(self) -> str:
        width = max([len(s.name) for s in self.stages] + [5])
        lines = ["Tessera render report", f"  {'stage':<{width}}  {'status':<7}  {'ms':>9}  detail"]
        for s in self.stages:
            status = "ran" if s.ran else "skipped"
            ms = f"{s.seconds * 1e3:9.2f}" if s.ran else f"{'-':>9}"
            lines.append(f"  {s.name:<{width}}  {status:<7}  {ms}  {s.detail}")
        lines.append(f"  {'total':<{width}}  {'':<7}  {self.total_seconds * 1e3:9.2f}")
        if self.counters:
            lines.append("  counters: " + ", ".join(f"{k}={v}" for k, v in self.counters.items()))
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)
