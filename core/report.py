"""The render report: the plan's decisions (plan.py: which steps ran, which were left out
and why, and how long each took), counters and warnings."""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

from .plan import Decision, Plan, Reason, Stage


@dataclass
class RenderReport:
    stages: Plan = field(default_factory=Plan)
    counters: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @property
    def plan(self) -> Plan:
        return self.stages

    def decide(self, step: str, stage: Stage, reason: Reason, **facts) -> Decision:
        """A decision with no time of its own (a step left out, or one run inside another)."""
        decision = Decision(step, stage, reason, facts)
        self.stages.append(decision)
        return decision

    @contextmanager
    def timed(self, step: str, stage: Stage, reason: Reason = Reason.ALWAYS, **facts):
        """A step that runs, timed; its facts may be added to the decision it yields."""
        decision = Decision(step, stage, reason, facts)
        start = time.perf_counter()
        try:
            yield decision
        finally:
            decision.seconds = time.perf_counter() - start
            self.stages.append(decision)

    @contextmanager
    def stage(self, name: str, detail: str = "", stage: Stage = Stage.POST):
        """A step outside the pipeline's prose table (anti-aliasing, second rasterizations), timed,
        that says itself what it did."""
        with self.timed(name, stage, Reason.REQUESTED) as decision:
            decision.note = detail
            yield decision

    def mark(self, name: str, detail: str = "", stage: Stage = Stage.POST) -> None:
        """A step outside the prose table that runs inside another one (no time of its own)."""
        self.decide(name, stage, Reason.REQUESTED).note = detail

    def ran(self, name: str) -> bool:
        return any(s.step == name and s.ran for s in self.stages)

    def skipped(self, name: str) -> bool:
        return any(s.step == name and not s.ran for s in self.stages)

    def seconds(self, name: str) -> float:
        return sum(s.seconds for s in self.stages if s.step == name)

    def record(self) -> dict:
        """The report as plain data (a JSON line of a job's report): each decision with its stage's and
        reason's names, its facts and its text."""
        stages = [dict(step=d.step, stage=d.stage.value, ran=d.ran, reason=d.reason.name, seconds=d.seconds,
                       facts={k: list(v) if isinstance(v, (tuple, set)) else v for k, v in d.facts.items()},
                       detail=d.detail) for d in self.stages]
        return dict(stages=stages, counters=dict(self.counters), warnings=list(self.warnings))

    @property
    def total_seconds(self) -> float:
        return sum(s.seconds for s in self.stages)

    def __str__(self) -> str:
        width = max([len(s.step) for s in self.stages] + [5])
        lines = ["Tessera render report", f"  {'stage':<{width}}  {'status':<7}  {'ms':>9}  detail"]
        for s in self.stages:
            status = "ran" if s.ran else "skipped"
            ms = f"{s.seconds * 1e3:9.2f}" if s.ran else f"{'-':>9}"
            lines.append(f"  {s.step:<{width}}  {status:<7}  {ms}  {s.detail}")
        lines.append(f"  {'total':<{width}}  {'':<7}  {self.total_seconds * 1e3:9.2f}")
        if self.counters:
            lines.append("  counters: " + ", ".join(f"{k}={v}" for k, v in self.counters.items()))
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)
