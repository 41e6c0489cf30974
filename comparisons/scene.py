"""Scene files: one TOML description of a dam-break experiment, shared by every solver.

The schema below is the one documented table of keys and defaults. Solver tables (`[sph]`, `[openfoam]`,
`[swe]`) are the solvers' own settings dataclasses, so their defaults live in one place. Loading checks
every key and value and raises `SceneError` with one line per problem, each naming the file, the key,
the value and what is allowed; nothing runs on a scene that does not load.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comparisons.adapters import REGISTRY, SOLVERS
from comparisons.experiments import EXPERIMENTS

QUANTITIES = ("profile", "front", "interface", "velocity")
REQUIRED = object()
MAX_OUTPUT_TIMES = 1000  # output times of a scene: each writes a frame and a row of every table
MAX_PROBES = 100  # pressure probes of a scene: each writes a row at every front sample
MAX_FILE_BYTES = 1 << 20  # a scene or campaign file is a few kB; a larger one is not a scene
FOLDER_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")
FOLDER_NAME_RULE = ("must be a safe folder name: 1-128 letters, digits, '.', '_' or '-', starting with a letter or "
                    "digit (it names a folder under --out)")


def is_folder_name(name: object) -> bool:
    """Whether `name` may name a folder under --out: FOLDER_NAME in full (no '/', '..', NUL, newline or space)."""
    return isinstance(name, str) and FOLDER_NAME.fullmatch(name) is not None


class SceneError(ValueError):
    """A scene file that cannot be used; the message lists every problem, one line each."""


@dataclass(frozen=True)
class Key:
    kind: type | tuple  # float, int, str, bool, or ("list", float) / ("list", str)
    default: Any
    unit: str
    doc: str
    limits: dict = dataclasses.field(default_factory=dict)


SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "name": Key(str, REQUIRED, "-", "scene name; names the output folder, so it must be a safe folder name: "
                    "1-128 letters, digits, '.', '_' or '-', starting with a letter or digit", {"folder_name": True}),
        "source": Key(str, REQUIRED, "-", "experiment or paper section that the scene reproduces"),
        "expected_runtime": Key(str, "", "-", "rough run time of each solver at the scene's resolution"),
    },
    "tank": {
        "length": Key(float, REQUIRED, "m", "tank length along x (back wall at x = 0)", {"gt": 0.0}),
        "height": Key(float, REQUIRED, "m", "tank height (bed at y = 0)", {"gt": 0.0}),
        "gate_x": Key(float, REQUIRED, "m", "gate position; the reservoir fills 0 < x < gate_x", {"gt": 0.0}),
    },
    "water": {
        "h0": Key(float, REQUIRED, "m", "reservoir depth upstream of the gate", {"gt": 0.0}),
        "h1": Key(float, 0.0, "m", "tail-water depth downstream of the gate; 0 = dry bed", {"ge": 0.0}),
    },
    "gate": {
        "lift_speed": Key(float, REQUIRED, "m/s", "speed at which the gate is lifted (table absent = "
                          "instantaneous release)", {"gt": 0.0}),
    },
    "output": {
        "end_time": Key(float, REQUIRED, "s", "physical time simulated after release", {"gt": 0.0}),
        "times": Key(("list", float), REQUIRED, "s", "output times of profiles and frames, increasing",
                     {"max_items": MAX_OUTPUT_TIMES}),
        "quantities": Key(("list", str), ["profile", "front"], "-", "any of " + ", ".join(QUANTITIES),
                          {"choices": QUANTITIES}),
        "front_samples": Key(int, 100, "-", "front positions recorded over the run", {"ge": 2, "le": 100_000}),
        "field_times": Key(("list", float), [], "s", "output times (each one of output.times) at which "
                           "field.csv holds the water fraction, reservoir share and velocity on a grid"),
        "figure_times": Key(("list", float), [], "s", "output times drawn in the report's snapshot figures "
                            "(each one of output.times); [] = all"),
        "probes": Key(("list", ("list", float)), [], "m", "pressure probes [[x, y], ...] inside the tank (a probe on "
                      "a wall lies on it: x = 0 or tank.length, y = 0); each writes its pressure at every front "
                      "sample to pressure.csv", {"max_items": MAX_PROBES}),
    },
    "interface": {
        "smoothing": Key(float, 0.0, "m", "smoothing length L of the reservoir-share field that the water-water "
                         "interface is measured on (comparisons.share), a physical length kept for every spacing; "
                         "0 = h0/20", {"ge": 0.0}),
        "bed_height": Key(float, 0.0, "m", "height above the bed of the interface's bed point (the study traced "
                          "it one particle size up); 0 = h0/50, the study's section-5 particle size", {"ge": 0.0}),
    },
    "physics": {
        "g": Key(float, 9.81, "m/s^2", "gravitational acceleration, passed to every solver", {"gt": 0.0}),
    },
    "reference": {
        "experiment": Key(str, "", "-", "experimental data set for the front (see comparisons.experiments)"),
        "front": Key(str, "swe", "-", "reference of the front-speed check: 'swe' or 'experiment'",
                     {"choices": ("swe", "experiment")}),
        "window": Key(("list", float), [], "s", "[t0, t1] over which front speeds are fitted; [] = whole run"),
        "pressure_window": Key(("list", float), [], "s", "[t0, t1] after the impact over which the first probe's "
                               "mean pressure is compared with the experiment's; [] = not compared"),
    },
}

SOLVER_TABLES = {name: adapter.settings_class for name, adapter in REGISTRY.items()}

CHECK_KEYS: dict[str, Key] = {
    "front_speed_rel_error": Key(float, REQUIRED, "-", "largest relative front-speed error against the "
                                 "reference", {"gt": 0.0}),
    "profile_l1": Key(float, 0.0, "-", "largest mean profile L1 error against the SWE profiles "
                      "(comparisons.metrics.profile_l1); 0 = not checked", {"ge": 0.0}),
    "contact_position_rel_error": Key(float, 0.0, "-", "largest distance of the interface's volume-equivalent "
                                      "contact from SWE's x0 + u2 t, over u2 t, at the output times in the "
                                      "window (comparisons.interfaces); 0 = not checked", {"ge": 0.0}),
    "contact_speed_rel_error": Key(float, 0.0, "-", "relative error of the contact's fitted speed against "
                                   "Stoker's u2 over the window; 0 = not checked", {"ge": 0.0}),
    "impact_time_rel_error": Key(float, 0.0, "-", "relative error of the time the first probe's filtered pressure "
                                 "first reaches the impact level against the experiment's (comparisons.metrics."
                                 "impact_time); 0 = not checked", {"ge": 0.0}),
    "pressure_mean_rel_error": Key(float, 0.0, "-", "relative error of the first probe's mean pressure over "
                                   "reference.pressure_window against the experiment's; 0 = not checked", {"ge": 0.0}),
    "why": Key(str, REQUIRED, "-", "where the thresholds come from (physics or measurement)"),
}


@dataclass(frozen=True)
class Scene:
    path: Path
    name: str
    source: str
    expected_runtime: str
    length: float
    height: float
    gate_x: float
    h0: float
    h1: float
    g: float
    lift_speed: float | None
    end_time: float
    times: tuple[float, ...]
    quantities: tuple[str, ...]
    front_samples: int
    field_times: tuple[float, ...]
    figure_times: tuple[float, ...]
    interface_smoothing: float  # m (comparisons.share)
    interface_bed_height: float  # m
    probes: tuple[tuple[float, float], ...]  # pressure probes (x, y), m
    experiment: str
    front_reference: str
    window: tuple[float, ...]
    pressure_window: tuple[float, ...]
    checks: dict[str, dict[str, Any]]
    settings: dict[str, Any]  # solver name -> its settings (the adapter's settings_class)
    raw: dict

    @property
    def wet_bed(self) -> bool:
        return self.h1 > 0.0

    @property
    def front_experiment(self) -> bool:
        """Whether reference.experiment names a front data set (rather than a pressure one)."""
        return bool(self.experiment) and EXPERIMENTS[self.experiment].kind == "front"

    def wants(self, quantity: str) -> bool:
        return quantity in self.quantities

    def is_field_time(self, t: float) -> bool:
        """Whether field.csv holds output time t."""
        return any(abs(t - tf) <= 1e-9 for tf in self.field_times)

    def digest(self, solver: str) -> str:
        """Content hash of everything a solver's result depends on: the scene less other solvers' tables."""
        others = set(SOLVER_TABLES) - {solver}
        kept = {k: v for k, v in self.raw.items() if k not in others and k != "checks"}
        return hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()[:16]


def _kind_name(kind) -> str:
    if isinstance(kind, tuple):
        inner = kind[1]
        return f"a list of {'lists of ' + inner[1].__name__ if isinstance(inner, tuple) else inner.__name__}"
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}[kind]


def _check_value(value, key: Key) -> tuple[Any, str | None]:
    """Return (converted value, None) or (None, what is allowed)."""
    kind = key.kind
    if isinstance(kind, tuple):
        if not isinstance(value, list):
            return None, f"must be {_kind_name(kind)}"
        if len(value) > key.limits.get("max_items", math.inf):
            return None, f"must hold at most {key.limits['max_items']} items, not {len(value)}"
        out = []
        for item in value:
            conv, why = _check_value(item, Key(kind[1], None, key.unit, key.doc, key.limits))
            if why:
                return None, f"every item {why.removeprefix('must be ')}" if why.startswith("must be") else why
            out.append(conv)
        return out, None
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return None, "must be a number"
        try:
            value = float(value)
        except OverflowError:
            return None, "must be a finite number (this integer is too large for a float)"
        if not math.isfinite(value):
            return None, "must be a finite number"
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return None, "must be an integer"
    elif kind is bool:
        if not isinstance(value, bool):
            return None, "must be true or false"
    elif kind is str:
        if not isinstance(value, str):
            return None, "must be a string"
    lim = key.limits
    if lim.get("folder_name") and not is_folder_name(value):
        return None, FOLDER_NAME_RULE
    if "choices" in lim and value not in lim["choices"]:
        return None, "must be one of " + ", ".join(repr(c) for c in lim["choices"])
    for op, test, word in (("gt", lambda a, b: a > b, ">"), ("ge", lambda a, b: a >= b, ">="),
                           ("lt", lambda a, b: a < b, "<"), ("le", lambda a, b: a <= b, "<=")):
        if op in lim and not test(value, lim[op]):
            return None, f"must be {word} {lim[op]}"
    return value, None


def _settings_schema(cls) -> dict[str, Key]:
    return {f.name: Key(f.type, f.default, f.metadata["unit"],
                        f.metadata["doc"], {k: v for k, v in f.metadata.items() if k not in ("unit", "doc")})
            for f in dataclasses.fields(cls)}


def full_schema() -> dict[str, dict[str, Key]]:
    """Every table of a scene file with its keys: the documented table of defaults."""
    out = dict(SCHEMA)
    for name, cls in SOLVER_TABLES.items():
        out[name] = _settings_schema(cls)
    return out


class Collector:
    """The problems found in one file (scene or campaign), one line each naming the file, key and value."""

    def __init__(self, path: Path | str):
        self.path = path
        self.problems: list[str] = []

    def bad(self, key: str, value, allowed: str):
        shown = "(missing)" if value is REQUIRED else repr(value)
        self.problems.append(f"{self.path}: key '{key}' = {shown}: {allowed}")

    def table(self, data: dict, section: str, schema: dict[str, Key], skip=frozenset()) -> dict:
        """Check `data` against `schema` (keys in `skip` are someone else's); return the converted values."""
        prefix = f"{section}." if section else ""
        out = {}
        for k, v in data.items():
            if k in skip:
                continue
            if k not in schema:
                self.bad(prefix + k, v, "unknown key; allowed: " + ", ".join(sorted(schema)))
        for k, key in schema.items():
            if k not in data:
                if key.default is REQUIRED:
                    self.bad(prefix + k, REQUIRED, f"required ({key.doc}, {_kind_name(key.kind)})")
                else:
                    out[k] = key.default
                continue
            conv, why = _check_value(data[k], key)
            if why:
                self.bad(prefix + k, data[k], why)
            else:
                out[k] = conv
        return out

    def sub(self, data: dict, name: str) -> dict:
        value = data.get(name, {})
        if not isinstance(value, dict):
            self.bad(name, value, "must be a table [" + name + "]")
            return {}
        return value


def _machine_memory() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError):
        return 8 << 30


def merge(data: dict, overrides: dict) -> dict:
    """A copy of `data` with `overrides` merged in, table by table (an override's value replaces the key's)."""
    out = copy.deepcopy(data)
    for k, v in overrides.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def flat_keys(overrides: dict, prefix: str = "") -> dict[str, Any]:
    """{"sph": {"dr": 0.5}} -> {"sph.dr": 0.5}."""
    out = {}
    for k, v in overrides.items():
        out.update(flat_keys(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def read_toml(path: Path) -> dict:
    """The tables of a TOML file (a UTF-8 byte-order mark is allowed); raise ValueError saying in one line why
    it cannot be read: missing, not a regular file (a directory, FIFO, device or broken or looping link),
    larger than MAX_FILE_BYTES, not UTF-8, not valid TOML, or nested too deeply to parse."""
    if not path.exists() and not path.is_symlink():
        raise FileNotFoundError(path)
    if not path.is_file():
        raise ValueError("not a regular file (a directory, FIFO, device, or a broken or looping link)")
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ValueError(f"{size} bytes; a scene or campaign file is at most {MAX_FILE_BYTES} bytes")
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"not UTF-8 text: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"not valid TOML: {exc}") from None
    except RecursionError:
        raise ValueError("not valid TOML: nested too deeply to parse") from None


def read_scene_file(path: str | os.PathLike) -> dict:
    """The tables of a scene file, unchecked; raise SceneError when it cannot be read as TOML."""
    path = Path(path)
    try:
        return read_toml(path)
    except FileNotFoundError:
        raise SceneError(f"{path}: no such scene file") from None
    except (OSError, ValueError) as exc:
        raise SceneError(f"{path}: {exc}") from None


def load_scene(path: str | os.PathLike, overrides: dict | None = None, solvers: tuple[str, ...] = SOLVERS,
               limits: bool = True) -> Scene:
    """Read and check a scene file for `solvers` (see `scene_from_data`)."""
    return scene_from_data(Path(path), read_scene_file(path), overrides, solvers, limits)


def _time_window(col: Collector, key: str, window, end: float | None) -> bool:
    """Check a [t0, t1] window of the scene file (0 <= t0 < t1 <= end); True when one is given and valid."""
    if not window:
        return False
    if len(window) != 2 or window[1] <= window[0] or window[0] < 0:
        col.bad(key, window, "must be [t0, t1] with 0 <= t0 < t1")
    elif end is not None and window[1] > end:
        col.bad(key, window, f"must end by output.end_time ({end})")
    else:
        return True
    return False


def scene_from_data(path: Path, raw: dict, overrides: dict | None = None, solvers: tuple[str, ...] = SOLVERS,
                    limits: bool = True) -> Scene:
    """Check the tables `raw` of the scene file `path`, with `overrides` (nested tables of scene keys, e.g.
    {"sph": {"dr": 0.01}}) merged into them first, so that they pass the same checks, and what each of
    `solvers` refuses to run (with `limits`, also a run estimated beyond this machine's memory or the CPU-hour
    limit: comparisons.adapters.base.MAX_CPU_HOURS); raise SceneError naming every bad key (and the overrides,
    when a problem may come from them)."""
    shown = str(path)
    if overrides:
        shown = f"{path} (with " + ", ".join(f"{k} = {v!r}" for k, v in flat_keys(overrides).items()) + ")"
    col = Collector(shown)
    data = merge(raw, overrides or {})

    for k, v in data.items():
        if k not in SCHEMA[""] and k not in SCHEMA and k not in SOLVER_TABLES and k != "checks":
            col.bad(k, v, "unknown key; allowed tables: " + ", ".join(sorted((set(SCHEMA) - {""}) |
                                                                         set(SOLVER_TABLES) | {"checks"})))
    top = col.table(data, "", SCHEMA[""], skip=SCHEMA.keys() | SOLVER_TABLES.keys() | {"checks"})
    tank = col.table(col.sub(data, "tank"), "tank", SCHEMA["tank"])
    water = col.table(col.sub(data, "water"), "water", SCHEMA["water"])
    gate = col.table(col.sub(data, "gate"), "gate", SCHEMA["gate"]) if "gate" in data else None
    output = col.table(col.sub(data, "output"), "output", SCHEMA["output"])
    physics = col.table(col.sub(data, "physics"), "physics", SCHEMA["physics"])
    interface = col.table(col.sub(data, "interface"), "interface", SCHEMA["interface"])
    reference = col.table(col.sub(data, "reference"), "reference", SCHEMA["reference"])
    solver_settings = {name: col.table(col.sub(data, name), name, _settings_schema(cls))
                       for name, cls in SOLVER_TABLES.items()}
    checks_raw = col.sub(data, "checks")
    checks = {}
    for solver, table in checks_raw.items():
        if solver not in SOLVERS:
            col.bad(f"checks.{solver}", table, "unknown solver; allowed: " + ", ".join(SOLVERS))
        elif not isinstance(table, dict):
            col.bad(f"checks.{solver}", table, f"must be a table [checks.{solver}]")
        else:
            checks[solver] = col.table(table, f"checks.{solver}", CHECK_KEYS)

    # Relations between keys, checked only where both sides loaded.
    L, H, xg = tank.get("length"), tank.get("height"), tank.get("gate_x")
    h0, h1 = water.get("h0"), water.get("h1")
    if L is not None and xg is not None and xg >= L:
        col.bad("tank.gate_x", xg, f"must lie inside the tank, 0 < gate_x < tank.length ({L})")
    if H is not None and h0 is not None and h0 >= H:
        col.bad("water.h0", h0, f"must be below the tank top, < tank.height ({H})")
    if h0 is not None and h1 is not None and h1 >= h0:
        col.bad("water.h1", h1, f"must be < water.h0 ({h0}); 0 = dry bed")
    end, times = output.get("end_time"), output.get("times")
    if times is not None:
        if not times:
            col.bad("output.times", times, "must hold at least one time")
        elif any(b <= a for a, b in zip(times, times[1:])):
            col.bad("output.times", times, "must be strictly increasing")
        elif times[0] <= 0.0:
            col.bad("output.times", times, "must be > 0 (t = 0 is the release)")
        elif end is not None and times[-1] > end:
            col.bad("output.times", times, f"must not pass output.end_time ({end})")
    field_times, figure_times = output.get("field_times") or [], output.get("figure_times") or []
    for key, chosen in (("field_times", field_times), ("figure_times", figure_times)):
        if times and chosen and not all(any(abs(f - t) <= 1e-9 for t in times) for f in chosen):
            col.bad(f"output.{key}", chosen, f"each must be one of output.times ({times})")
    quantities = output.get("quantities") or []
    if "interface" in quantities and h1 == 0.0:
        col.bad("output.quantities", quantities, "'interface' needs tail water (water.h1 > 0)")
    window = reference.get("window")
    _time_window(col, "reference.window", window, end)
    probes = output.get("probes") or []
    for probe in probes:
        if len(probe) != 2:
            col.bad("output.probes", probe, "each probe must be [x, y]")
        elif L is not None and H is not None and not (0.0 <= probe[0] <= L and 0.0 <= probe[1] <= H):
            col.bad("output.probes", probe, f"must lie in the tank, 0 <= x <= tank.length ({L}), 0 <= y <= "
                    f"tank.height ({H})")
    pressure_window = reference.get("pressure_window")
    if _time_window(col, "reference.pressure_window", pressure_window, end) and not probes:
        col.bad("reference.pressure_window", pressure_window, "needs output.probes")
    if reference.get("front") == "experiment" and not reference.get("experiment"):
        col.bad("reference.front", "experiment", "needs reference.experiment naming the data set")
    experiment = reference.get("experiment")
    if experiment and experiment not in EXPERIMENTS:
        col.bad("reference.experiment", experiment, "must be one of " + ", ".join(sorted(EXPERIMENTS)))
    elif experiment and reference.get("front") == "experiment" and EXPERIMENTS[experiment].kind != "front":
        col.bad("reference.front", "experiment", f"needs a front data set; {experiment} measures "
                f"{EXPERIMENTS[experiment].kind}")
    elif pressure_window and (not experiment or EXPERIMENTS[experiment].kind != "pressure"):
        col.bad("reference.pressure_window", pressure_window, "needs reference.experiment naming a pressure data set")
    if col.problems:
        raise SceneError("\n".join(col.problems))

    scene = Scene(
        path=path, name=top["name"], source=top["source"], expected_runtime=top["expected_runtime"],
        length=tank["length"], height=tank["height"], gate_x=tank["gate_x"], h0=water["h0"], h1=water["h1"],
        g=physics["g"], lift_speed=gate["lift_speed"] if gate else None,
        end_time=output["end_time"], times=tuple(output["times"]), quantities=tuple(dict.fromkeys(quantities)),
        front_samples=output["front_samples"], field_times=tuple(field_times),
        figure_times=tuple(figure_times or output["times"]),
        interface_smoothing=interface["smoothing"] or water["h0"] / 20,
        interface_bed_height=interface["bed_height"] or water["h0"] / 50, experiment=reference["experiment"],
        front_reference=reference["front"], window=tuple(reference["window"]),
        probes=tuple((float(p[0]), float(p[1])) for p in probes),
        pressure_window=tuple(reference["pressure_window"]),
        checks=checks,
        settings={name: cls(**solver_settings[name]) for name, cls in SOLVER_TABLES.items()}, raw=data,
    )
    for solver in solvers:
        for key, value, why in REGISTRY[solver].refusals(scene, _machine_memory(), limits):
            col.bad(key, value, why)
    if col.problems:
        raise SceneError("\n".join(col.problems))
    return scene


def schema_markdown() -> str:
    """The documented table of scene keys and defaults, as Markdown (written to docs/scenes.md)."""
    lines = ["| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
    for section, keys in full_schema().items():
        for k, key in keys.items():
            name = f"{section}.{k}" if section else k
            default = "required" if key.default is REQUIRED else json.dumps(key.default)
            lines.append(f"| `{name}` | {_kind_name(key.kind)} | {default} | {key.unit} | {key.doc} |")
    for k, key in CHECK_KEYS.items():
        default = "required" if key.default is REQUIRED else json.dumps(key.default)
        lines.append(f"| `checks.<solver>.{k}` | {_kind_name(key.kind)} | {default} | {key.unit} | {key.doc} |")
    return "\n".join(lines)
