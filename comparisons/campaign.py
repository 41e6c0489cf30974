"""Campaigns: a set of scenes x solvers x resolution tiers, declared in a TOML file (run by
comparisons.execution).

A campaign file (`scenes/campaigns/<name>.toml`; the file's stem is the campaign's name):

    about = "what the campaign is for"
    expected_runtime = "about 2 minutes on 2 cores"
    scenes = ["exp_koshizuka_oka.toml", "sec3_wet_bed_h1_4.5.toml"]   # relative to scenes/
    solvers = ["swe", "sph", "openfoam"]                                # default: all three

    [overrides."sec3_wet_bed_h1_4.5.toml"]   # optional: changes to one scene, in every tier
    output = { end_time = 4.0, times = [2.0, 3.0, 4.0] }

    [tiers.h0_20]            # a resolution tier; its name names the folder runs/<campaign>/<tier>/
    per_h0 = 20              # sph.dr = openfoam.cell = h0 / 20 in each scene (0 or absent: the scene's own)
    scenes = ["exp_koshizuka_oka.toml"]     # optional: the tier runs only these of the campaign's scenes
    solvers = ["swe", "sph"]                # optional: and only these of its solvers
    sph = { dt = 0.0 }       # any other scene keys, merged into every scene of the tier

    [tiers.h0_20_changed]    # a fallback tier: it repeats a scene of tier h0_20 only where h0_20's run of it
    fallback_for = "h0_20"   # failed on its own (a stability guard): the smallest change that runs, beside the
    sph = { alpha = 0.1 }    # scheme that did not; where h0_20 ran, it costs nothing

A scene is loaded with its overrides merged in (scene file <- overrides.<file> <- tier tables <- per_h0), so
that they pass the scene loader's checks. A tier whose SPH spacing does not divide a water depth is refused:
the SPH lattice holds whole layers of particles, so it would simulate another depth than the scene's.

A fallback tier's run of a scene is needed when the run of the same scene and solver in the tier it falls back
for failed on its own (for a reference solver such as SWE: when any of that tier's grid runs of the scene did);
until that tier has run, it waits (`Campaign.primaries`, `store.fallback_waits`).

A run is one (tier, scene, solver); its folder is `<root>/<campaign>/<tier>/<scene>/<solver>/` under a runs
folder (its scratch and outputs) and under the results store (its entry).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from comparisons.adapters import REGISTRY, SOLVERS
from comparisons.runs import run_folder
from comparisons.scene import (FOLDER_NAME_RULE, REQUIRED, Collector, Key, Scene, SceneError, flat_keys,
                               is_folder_name, merge, read_scene_file, read_toml, scene_from_data)

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"
CAMPAIGNS = SCENES / "campaigns"

CAMPAIGN_KEYS = {
    "about": Key(str, "", "-", "what the campaign is for"),
    "expected_runtime": Key(str, "", "-", "rough wall time of the whole campaign"),
    "scenes": Key(("list", str), REQUIRED, "-", "scene files, relative to scenes/"),
    "solvers": Key(("list", str), list(SOLVERS), "-", "solvers to run", {"choices": SOLVERS}),
}
TIER_KEYS = {
    "per_h0": Key(float, 0.0, "-", "sph.dr = openfoam.cell = h0 / per_h0; 0 = the scene's own", {"ge": 0.0}),
    "scenes": Key(("list", str), [], "-", "the campaign's scenes that this tier runs; [] = all"),
    "solvers": Key(("list", str), [], "-", "the campaign's solvers that this tier runs; [] = all",
                   {"choices": SOLVERS}),
    "fallback_for": Key(str, "", "-", "a tier of the file whose scenes this tier repeats only where their run "
                        "failed on its own; \"\" = always runs"),
}
GRID_SOLVERS = tuple(a for a in REGISTRY.values() if not a.reference)  # per_h0 sets their grid size


class CampaignError(ValueError):
    """A campaign file that cannot be used; one line per problem, naming the file, the key and the value."""


@dataclass(frozen=True)
class Run:
    """One (tier, scene, solver) of a campaign."""
    campaign: str
    tier: str
    scene: Scene
    solver: str
    overrides: dict  # what the tier changed in the scene file, as nested tables

    def folder(self, out: Path) -> Path:
        return run_folder(self.scene, self.solver, Path(out) / self.campaign / self.tier)

    @property
    def label(self) -> str:
        return f"{self.tier}/{self.scene.name}/{self.solver}"

    def resolution(self) -> float:
        """The run's grid size in m: particle spacing, cell size or SWE sampling interval."""
        return REGISTRY[self.solver].resolution(self.scene)


@dataclass(frozen=True)
class Campaign:
    path: Path
    name: str
    about: str
    expected_runtime: str
    solvers: tuple[str, ...]
    tiers: dict[str, dict]                # tier -> its table in the file
    scenes: dict[str, tuple[tuple[Scene, dict], ...]]  # tier -> (scene with overrides applied, overrides)
    primaries: dict[str, tuple[Run, ...]] = field(default_factory=dict)  # a fallback run's label -> the runs
    # whose failing on its own makes it needed (kept when a sitting selects tiers, scenes or solvers)

    @property
    def runs(self) -> list[Run]:
        return [Run(self.name, tier, scene, solver, overrides) for tier, scenes in self.scenes.items()
                for scene, overrides in scenes for solver in self.solvers
                if solver in (self.tiers[tier].get("solvers") or self.solvers)]


def campaign_path(name_or_path: str | os.PathLike) -> Path:
    """`smoke` -> scenes/campaigns/smoke.toml; an existing path is taken as it is."""
    path = Path(name_or_path)
    return path if path.suffix == ".toml" or path.exists() else CAMPAIGNS / f"{name_or_path}.toml"


def tier_overrides(tier: dict, scene_overrides: dict, h0: float | None) -> dict:
    """A scene's overrides in a tier: the campaign's overrides of that scene, then the tier's scene tables,
    then per_h0 as sph.dr and openfoam.cell (= h0 / per_h0)."""
    out = merge(scene_overrides, {k: v for k, v in tier.items() if k not in TIER_KEYS})
    n = tier.get("per_h0") or 0.0
    if n and h0:
        out = merge(out, {a.name: {a.resolution_key.split(".")[1]: h0 / n} for a in GRID_SOLVERS})
    return out


def _h0(data: dict) -> float | None:
    """water.h0 of a scene's tables before any check (None when it is not a positive number: the scene loader
    says why)."""
    water = data.get("water")
    h0 = water.get("h0") if isinstance(water, dict) else None
    return h0 if isinstance(h0, (int, float)) and not isinstance(h0, bool) and h0 > 0 else None


def load_campaign(name_or_path: str | os.PathLike, limits: bool = True) -> Campaign:
    """Read and check a campaign file and every scene of every tier for the solvers that run it (with `limits`,
    also each run's estimated memory and CPU time: `scene.scene_from_data`); raise CampaignError naming each
    problem."""
    path = campaign_path(name_or_path)
    col = Collector(path)
    if not is_folder_name(path.stem):
        raise CampaignError(f"{path}: the campaign's name {path.stem!r} (its file's stem) {FOLDER_NAME_RULE}")
    try:
        data = read_toml(path)
    except FileNotFoundError:
        known = ", ".join(sorted(p.stem for p in CAMPAIGNS.glob("*.toml")))
        raise CampaignError(f"{path}: no such campaign file (shipped campaigns: {known})") from None
    except (OSError, ValueError) as exc:
        raise CampaignError(f"{path}: {exc}") from None
    top = col.table(data, "", CAMPAIGN_KEYS, skip={"tiers", "overrides"})
    listed = top.get("scenes", [])
    if "scenes" in top and not listed:
        col.bad("scenes", [], "must name at least one scene file")
    for file in listed:
        if not (SCENES / file).is_file():
            col.bad("scenes", file, f"no such scene file {SCENES / file}")
    if "solvers" in top and not top["solvers"]:
        col.bad("solvers", [], "must name at least one of " + ", ".join(SOLVERS))
    overrides = col.sub(data, "overrides")
    for file, table in overrides.items():
        if file not in listed:
            col.bad(f"overrides.{file}", table, "must name one of the campaign's scenes: " + ", ".join(listed))
        elif not isinstance(table, dict):
            col.bad(f"overrides.{file}", table, f'must be a table [overrides."{file}"] of scene keys')
    tiers_raw = col.sub(data, "tiers")
    if "tiers" not in data or data["tiers"] == {}:
        col.bad("tiers", data.get("tiers", REQUIRED), "needs at least one table [tiers.<name>]")
    tiers: dict[str, dict] = {}
    for name, tier in tiers_raw.items():
        if not is_folder_name(name):
            col.bad(f"tiers.{name!r}", tier, f"the tier name {FOLDER_NAME_RULE}")
            continue
        if not isinstance(tier, dict):
            col.bad(f"tiers.{name}", tier, f"must be a table [tiers.{name}]")
            continue
        checked = col.table(tier, f"tiers.{name}", TIER_KEYS, skip={k for k in tier if k not in TIER_KEYS})
        for k, v in tier.items():
            if k not in TIER_KEYS and not isinstance(v, dict):
                col.bad(f"tiers.{name}.{k}", v, "must be per_h0, scenes, or a scene table such as "
                        f"tiers.{name}.sph = {{ dr = 0.01 }}")
        for solver in checked.get("solvers", []):
            if solver not in top.get("solvers", SOLVERS):
                col.bad(f"tiers.{name}.solvers", solver, "must be one of the campaign's solvers: "
                        + ", ".join(top.get("solvers", SOLVERS)))
        for file in checked.get("scenes", []):
            if file not in listed:
                col.bad(f"tiers.{name}.scenes", file, "must be one of the campaign's scenes: " + ", ".join(listed))
        if tier.get("per_h0") and any(a.resolution_key.split(".")[1] in tier.get(a.name, {}) for a in GRID_SOLVERS):
            keys = " and ".join(a.resolution_key for a in GRID_SOLVERS)
            col.bad(f"tiers.{name}.per_h0", tier["per_h0"], f"sets {keys}: give either per_h0 or those keys, not both")
        tiers[name] = tier
    for name, tier in tiers.items():
        of = tier.get("fallback_for")
        if of and (of not in tiers or of == name or tiers[of].get("fallback_for")):
            col.bad(f"tiers.{name}.fallback_for", of, "must name another tier of the file that is not itself a "
                    "fallback: " + ", ".join(t for t in tiers if t != name and not tiers[t].get("fallback_for")))
        elif of:
            theirs = tiers[of].get("scenes") or listed
            for file in tier.get("scenes") or listed:
                if file not in theirs:
                    col.bad(f"tiers.{name}.scenes", file, f"a fallback for tier {of} repeats its scenes only: "
                            + ", ".join(theirs))
            theirs = tiers[of].get("solvers") or top.get("solvers", SOLVERS)
            for solver in tier.get("solvers") or top.get("solvers", SOLVERS):
                if solver not in theirs:
                    col.bad(f"tiers.{name}.solvers", solver, f"a fallback for tier {of} repeats its solvers only: "
                            + ", ".join(theirs))
    if col.problems:
        raise CampaignError("\n".join(col.problems))

    solvers = tuple(dict.fromkeys(top["solvers"]))
    scenes: dict[str, tuple[tuple[Scene, dict], ...]] = {}
    files: dict[str, dict] = {}  # each scene file read once
    for tier_name, tier in tiers.items():
        loaded = []
        for file in tier.get("scenes") or listed:
            mine = overrides.get(file, {})
            try:
                if file not in files:
                    files[file] = read_scene_file(SCENES / file)
                data = files[file]
                changes = tier_overrides(tier, mine, _h0(merge(data, tier_overrides(tier, mine, None))))
                scene = scene_from_data(SCENES / file, data, changes, tuple(tier.get("solvers") or solvers), limits)
            except SceneError as exc:
                col.problems += [f"{path}: tier '{tier_name}': {line}" for line in str(exc).splitlines()]
                continue
            if scene.front_reference == "swe" and "swe" not in solvers:
                col.bad("solvers", top["solvers"], f"must include 'swe': {file} compares its fronts with the SWE "
                        "run (reference.front = 'swe')")
            loaded.append((scene, changes))
        names = [s.name for s, _ in loaded]
        for n in sorted({n for n in names if names.count(n) > 1}):
            col.bad("scenes", listed, f"two scene files have the name '{n}' (it names the run folder)")
        scenes[tier_name] = tuple(loaded)
    if col.problems:
        raise CampaignError("\n".join(dict.fromkeys(col.problems)))
    campaign = Campaign(path=path, name=path.stem, about=top["about"], expected_runtime=top["expected_runtime"],
                        solvers=solvers, tiers=tiers, scenes=scenes)
    return replace(campaign, primaries=_primaries(campaign))


def _primaries(campaign: Campaign) -> dict[str, tuple[Run, ...]]:
    """Each fallback run's label -> the runs of the tier it falls back for whose failing on its own makes it
    needed: the run of the same scene and solver; for a reference solver, that tier's grid runs of the scene by
    the fallback tier's grid solvers."""
    runs, out = campaign.runs, {}
    for run in runs:
        of = campaign.tiers[run.tier].get("fallback_for")
        if not of:
            continue
        mine = {r.solver for r in runs if r.tier == run.tier and r.scene.name == run.scene.name}
        solvers = {s for s in mine if not REGISTRY[s].reference} if REGISTRY[run.solver].reference else {run.solver}
        out[run.label] = tuple(r for r in runs if r.tier == of and r.scene.name == run.scene.name
                               and r.solver in solvers)
    return out


def overrides_text(run: Run) -> str:
    """The tier's overrides of a run's scene as `key = value`, for captions."""
    return ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v!r}"
                     for k, v in flat_keys(run.overrides).items()) or "none"
