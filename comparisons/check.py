"""CI checks: every bound a scene declares in `[checks.<solver>]`, evaluated on a campaign's records.

A check passes only when its run is `ok`, was read back (verified, current code version, same scene) and
its value is within the bound. A failed, missing or refused run, or a missing reference, fails the check.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from comparisons.results import Errors, RunResult

# Each bound a scene may declare (comparisons.scene.CHECK_KEYS, less "why") and the error it bounds.
MEASURES: dict[str, Callable[[Errors], float]] = {
    "front_speed_rel_error": lambda e: e.front_speed_rel_error,
    "profile_l1": lambda e: e.profile_l1,
    "contact_position_rel_error": lambda e: e.contact_position_rel_error,
    "contact_speed_rel_error": lambda e: e.contact_speed_rel_error,
    "impact_time_rel_error": lambda e: e.impact_time_rel_error,
    "pressure_mean_rel_error": lambda e: e.pressure_mean_rel_error,
}


@dataclass
class Check:
    scene: str
    scene_file: str
    tier: str
    solver: str
    quantity: str
    value: float
    threshold: float
    why: str
    problem: str = ""  # why there is no value
    earlier: str = ""  # the value of the entry's last result by other code (comparisons.store history)

    @property
    def passed(self) -> bool:
        return not self.problem and self.value <= self.threshold

    def line(self) -> str:
        word = "PASS" if self.passed else "FAIL"
        text = (f"{word} scene={self.scene} tier={self.tier} solver={self.solver} quantity={self.quantity} "
                f"value={self.value:.4g} threshold={self.threshold:.4g}")
        return text + (f" ({self.problem})" if self.problem else "") + (f" [{self.earlier}]" if self.earlier else "")


def _earlier(r: RunResult, quantity: str, value: float) -> str:
    """How the quantity moved since the entry's last result by other code: 'rose from 0.005 (code X)'."""
    from comparisons.store import read_history
    for h in read_history(r.folder):
        before = h.get(quantity)
        if before is not None and h.get("code_version") != (r.record.code_version if r.record else None):
            word = "rose" if value > before else "fell" if value < before else "stayed"
            return f"{word} from {before:.4g} with code {h['code_version']}"
    return ""


def checks(results: list[RunResult]) -> list[Check]:
    """One Check per declared bound (a bound of 0 is not checked) of each run of a solver the scene checks."""
    out = []
    for r in results:
        table = r.run.scene.checks.get(r.run.solver)
        if not table:
            continue
        for quantity, measure in MEASURES.items():
            if not table[quantity]:
                continue
            value, problem = math.nan, ""
            if r.record is None:
                problem = r.problem if r.status == "not-run" else f"refused: {r.problem}"
            elif r.stale:
                problem = f"stale: {r.stale}"
            elif r.status != "ok":
                problem = f"run {r.status}: {r.record.reason}"
            elif r.errors is None or not math.isfinite(measure(r.errors)):
                problem = "no value: the run or its reference (SWE run or experiment) has no data for it"
            else:
                value = measure(r.errors)
            out.append(Check(r.run.scene.name, str(r.run.scene.path), r.run.tier, r.run.solver, quantity, value,
                             table[quantity], table["why"], problem, _earlier(r, quantity, value)))
    return out


AGREEMENT_SPACINGS = 0.25  # two runs of the same code agree when their positions differ by at most this many grid sizes
AGREEMENT_POSITIONS = {"fronts": "x_front", "profiles": "eta"}


def agreement(results: list[RunResult], reference: list[RunResult]) -> list[Check]:
    """One check per run that is current and ok in both: its fronts and free surface agree with the
    reference entry's (another store, or a fresh run of the same code) within AGREEMENT_SPACINGS grid sizes at
    every shared sample. The same code on another machine may round differently (its vector width), so not bit
    for bit."""
    ref = {r.run.label: r for r in reference}
    out = []
    for r in results:
        other = ref.get(r.run.label)
        if r.status != "ok" or other is None or other.status != "ok":
            continue
        bound = AGREEMENT_SPACINGS * r.resolution
        worst, problem = 0.0, ""
        for table, column in AGREEMENT_POSITIONS.items():
            if (table in r.tables) != (table in other.tables):
                problem = f"{table}.csv in one entry only"
            elif table in r.tables:
                keys = [c for c in r.tables[table].columns if c != column]
                both = r.tables[table].merge(other.tables[table], on=keys, suffixes=("", "_ref"))
                if len(both) != len(r.tables[table]):
                    problem = f"{table}.csv samples differ"
                if (both[column].isna() != both[f"{column}_ref"].isna()).any():
                    problem = f"{table}.csv: a value missing in one entry only"
                diff = (both[column] - both[f"{column}_ref"]).abs()
                worst = max(worst, float(diff.max()) if diff.notna().any() else 0.0)
        out.append(Check(r.run.scene.name, str(r.run.scene.path), r.run.tier, r.run.solver, "agreement_m", worst,
                         bound, f"the same code agrees with the reference store to {AGREEMENT_SPACINGS} grid "
                         "sizes", problem))
    return out
