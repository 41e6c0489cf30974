"""Write an interFoam (VOF, water + air) dam-break case from plain parameters.

The tank is a uniform 2D blockMesh grid, one cell thick with `empty` front and back faces. Bed and end
walls are `slip` (the frictionless bed of the study; the walls are slip too, so that no boundary layer
forms at either end). The top is open atmosphere (totalPressure p_rgh, pressureInletOutletVelocity U,
inletOutlet alpha). Water starts at rest: depth h0 for 0 < x < gate_x and h1 downstream (none for a dry
bed). The initial volume fraction of every cell is its exact overlap with those rectangles,

    alpha = ( |[x_a, x_b] n [0, gate_x]| |[y_a, y_b] n [0, h0]|
            + |[x_a, x_b] n [gate_x, L]| |[y_a, y_b] n [0, h1]| ) / (dx dy),

so the initial water volume is exact whether or not h0, h1 and gate_x fall on cell faces. With a tracer,
the two terms are written as the two water bodies `tracer.reservoir` and `tracer.tail`, each carried by a
`scalarTransport` function object restricted to the water phase: ds/dt + div(alphaPhi0.water s) = 0 with
the compressed water flux (v1912's default `alphaPhiUn` stays zero in interFoam). Each body's tracer volume
is conserved, but cell by cell the two do not add up to alpha.water (the flux alphaPhi0 s_f is that of a
concentration, not of a volume fraction), so the body a cell's water belongs to is read from the label
c = s_res / (s_res + s_tail) (see reader.py).

Output times are hit exactly by running in segments: one interFoam run per interval between consecutive
output times, each with `writeControl adjustable` and an interval that divides its segment (OpenFOAM
counts write times from the start time of a run, so every segment ends on a write).
"""
from __future__ import annotations

import dataclasses
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from foamlib import DimensionSet, FoamFile

from openfoam_cases.config import MIN_CELLS_H0, FoamSettings

# Fluid properties (SI): water and air at 20 C, as in OpenFOAM's damBreak tutorial.
WATER = {"nu": 1e-6, "rho": 1000.0}
AIR = {"nu": 1.48e-5, "rho": 1.0}
SIGMA = 0.07  # N/m, water-air surface tension
TRACERS = ("tracer.reservoir", "tracer.tail")
PROBE_INSET = 1e-3  # of a cell: how far a probe on a boundary is moved into the mesh


class CaseError(ValueError):
    """Parameters that cannot make a case; the message lists every problem, one line each."""


@dataclass(frozen=True)
class DamBreakCase:
    """A 2D dam break in a closed-ended tank open at the top; lengths in m, times in s.

    `output_times` are written exactly; `samples` more writes are spread over the run (for the front
    history). `tracer` adds the two water-body tracers (needs h1 > 0). `probes` (x, y) record p and p_rgh at
    every time step (`probe_locations`). `fixed_dt` switches the adjustable
    time step off (for tests of what a too-large step does); None = adjustable with the settings' limits.
    """
    length: float
    height: float
    gate_x: float
    h0: float
    h1: float
    end_time: float
    output_times: tuple[float, ...] = ()
    samples: int = 50
    tracer: bool = False
    settings: FoamSettings = field(default_factory=FoamSettings)
    g: float = 9.81
    fixed_dt: float | None = None
    probes: tuple[tuple[float, float], ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "output_times", tuple(float(t) for t in self.output_times))
        object.__setattr__(self, "probes", tuple((float(x), float(y)) for x, y in self.probes))
        problems = self.problems()
        if problems:
            raise CaseError("\n".join(problems))

    def problems(self) -> list[str]:
        """Every reason why these parameters cannot make a case (empty when they can)."""
        out = []
        for name in ("length", "height", "gate_x", "h0", "end_time", "g"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                out.append(f"{name} = {v!r}: must be a finite number > 0")
        if out:
            return out
        if not 0 < self.gate_x < self.length:
            out.append(f"gate_x = {self.gate_x}: must lie inside the tank, 0 < gate_x < length ({self.length})")
        if not self.h0 < self.height:
            out.append(f"h0 = {self.h0}: must be below the tank top, < height ({self.height})")
        if not 0 <= self.h1 < self.h0:
            out.append(f"h1 = {self.h1}: must satisfy 0 <= h1 < h0 ({self.h0}); 0 = dry bed")
        times = self.output_times
        if any(b <= a for a, b in zip(times, times[1:])):
            out.append(f"output_times = {list(times)}: must be strictly increasing")
        if times and not (times[0] > 0 and times[-1] <= self.end_time):
            out.append(f"output_times = {list(times)}: must lie in (0, end_time = {self.end_time}]")
        if not (isinstance(self.samples, int) and self.samples >= 1):
            out.append(f"samples = {self.samples!r}: must be an integer >= 1")
        if self.tracer and self.h1 == 0:
            out.append("tracer = True: needs tail water (h1 > 0) to tell the two water bodies apart")
        for x, y in self.probes:
            if not (0.0 <= x <= self.length and 0.0 <= y <= self.height):
                out.append(f"probes: ({x}, {y}) must lie in the tank, 0 <= x <= length ({self.length}), "
                           f"0 <= y <= height ({self.height})")
        if self.fixed_dt is not None and not (math.isfinite(self.fixed_dt) and self.fixed_dt > 0):
            out.append(f"fixed_dt = {self.fixed_dt!r}: must be a number > 0, or None for an adjustable step")
        out += settings_problems(self.settings)
        if self.tracer and self.settings.interface == "multiphase":
            out.append("settings.interface = 'multiphase': the multiphaseInterFoam case is not built; "
                       "use 'tracer' (scalarTransport tracers in interFoam)")
        if not out and self.h0 / self.dy < MIN_CELLS_H0:
            out.append(f"settings.cell = {self.settings.cell}: gives {self.h0 / self.dy:.2g} cells across "
                       f"h0 = {self.h0}; needs at least {MIN_CELLS_H0}")
        return out

    def probe_locations(self) -> list[list[float]]:
        """Where OpenFOAM samples each probe, on the mid-plane of the one-cell-thick 2D mesh: a point on a boundary
        lies in no cell, so one closer to a boundary than PROBE_INSET of a cell is moved in to that distance; the
        probes interpolate cell-point (from the point values, which reach the walls), so a wall probe reads the
        wall's pressure."""
        dx, dy, e = self.dx, self.dy, PROBE_INSET
        return [[min(max(x, e * dx), self.length - e * dx), min(max(y, e * dy), self.height - e * dy), 0.5 * dx]
                for x, y in self.probes]

    @property
    def cell(self) -> float:
        """The requested cell size: settings.cell, or h0/20 when it is 0."""
        return self.settings.cell_size(self.h0)

    @property
    def nx(self) -> int:
        return max(1, round(self.length / self.cell))

    @property
    def ny(self) -> int:
        return max(1, round(self.height / self.cell))

    @property
    def dx(self) -> float:
        """Cell width, length / nx (the requested cell rounded so that cells fill the tank)."""
        return self.length / self.nx

    @property
    def dy(self) -> float:
        return self.height / self.ny

    @property
    def cells(self) -> int:
        return self.nx * self.ny

    @property
    def wave_speed(self) -> float:
        """sqrt(g h0): the speed of the rarefaction head; 2 sqrt(g h0) is the dry-bed front speed."""
        return math.sqrt(self.g * self.h0)

    @property
    def first_dt(self) -> float:
        """Initial time step: a tenth of the Courant-limited step at the dry-bed front speed 2 sqrt(g h0)."""
        if self.fixed_dt is not None:
            return self.fixed_dt
        courant_dt = self.settings.max_co * min(self.dx, self.dy) / (2 * self.wave_speed)
        return min(self.settings.max_dt, 0.1 * courant_dt)

    @property
    def dt_floor(self) -> float:
        """Time step below which the run counts as diverging: 1/1000 of the Courant-limited step at the
        front speed 2 sqrt(g h0), i.e. a velocity 1000 times any the flow can reach by gravity alone."""
        return 1e-3 * self.settings.max_co * min(self.dx, self.dy) / (2 * self.wave_speed)

    def segments(self) -> list[tuple[float, float, float]]:
        """(start, end, write interval) of each interFoam run: one per span between consecutive output
        times (and the end time), with about `samples` writes spread over the whole run in proportion."""
        ends = sorted(set(self.output_times) | {self.end_time})
        out, start = [], 0.0
        for end in ends:
            m = max(1, round(self.samples * (end - start) / self.end_time))
            out.append((start, end, (end - start) / m))
            start = end
        return out

    def initial_fractions(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact volume fractions of the reservoir and the tail water in each cell, blockMesh order
        (x fastest, then y), each of length nx * ny."""
        def overlap(n, d, lo, hi):
            """Fraction of each of n cells of width d (index space, so that full cells give exactly 1)
            that lies in [lo, hi]."""
            i = np.arange(n)
            return np.clip(np.minimum(i + 1, hi / d) - np.maximum(i, lo / d), 0.0, 1.0)

        up = np.outer(overlap(self.ny, self.dy, 0.0, self.h0), overlap(self.nx, self.dx, 0.0, self.gate_x))
        down = np.outer(overlap(self.ny, self.dy, 0.0, self.h1),
                        overlap(self.nx, self.dx, self.gate_x, self.length))
        return up.ravel(), down.ravel()


def settings_problems(settings: FoamSettings) -> list[str]:
    """Check each FoamSettings value against the limits in its field metadata (gt, ge, le, choices)."""
    out = []
    for f in dataclasses.fields(FoamSettings):
        v = getattr(settings, f.name)
        meta = f.metadata
        if f.type in ("float", float) and (isinstance(v, bool) or not isinstance(v, (int, float))
                                           or not math.isfinite(v)):
            out.append(f"settings.{f.name} = {v!r}: must be a finite number")
            continue
        if f.type in ("int", int) and (isinstance(v, bool) or not isinstance(v, int)):
            out.append(f"settings.{f.name} = {v!r}: must be an integer")
            continue
        if "choices" in meta and v not in meta["choices"]:
            out.append(f"settings.{f.name} = {v!r}: must be one of " + ", ".join(map(repr, meta["choices"])))
        for key, ok, word in (("gt", lambda a, b: a > b, ">"), ("ge", lambda a, b: a >= b, ">="),
                              ("le", lambda a, b: a <= b, "<=")):
            if key in meta and not isinstance(v, str) and not ok(v, meta[key]):
                out.append(f"settings.{f.name} = {v!r}: must be {word} {meta[key]}")
    return out


def _write(path: Path, class_: str, entries: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)
    file = FoamFile(path)
    with file:
        file["FoamFile"] = {"version": 2.0, "format": "ascii", "class": class_,
                            "location": f'"{path.parent.name}"', "object": path.name}
        for k, v in entries.items():
            file[k] = v


def _block_mesh(case: DamBreakCase) -> dict:
    L, H, dz = case.length, case.height, case.dx
    return {
        "scale": 1,
        "vertices": [[0, 0, 0], [L, 0, 0], [L, H, 0], [0, H, 0], [0, 0, dz], [L, 0, dz], [L, H, dz], [0, H, dz]],
        "blocks": ["hex", [0, 1, 2, 3, 4, 5, 6, 7], [case.nx, case.ny, 1], "simpleGrading", [1, 1, 1]],
        "edges": [],
        "boundary": [
            ("bed", {"type": "wall", "faces": [[1, 5, 4, 0]]}),
            ("leftWall", {"type": "wall", "faces": [[0, 4, 7, 3]]}),
            ("rightWall", {"type": "wall", "faces": [[2, 6, 5, 1]]}),
            ("atmosphere", {"type": "patch", "faces": [[3, 7, 6, 2]]}),
            ("frontAndBack", {"type": "empty", "faces": [[0, 3, 2, 1], [4, 5, 6, 7]]}),
        ],
        "mergePatchPairs": [],
    }


TIME_PRECISION = 10  # digits of a time folder's name; interFoam widens it by itself when names would collide


def control_dict(case: DamBreakCase, start: float, end: float, interval: float,
                 time_precision: int = TIME_PRECISION) -> dict:
    """controlDict of the segment start..end (restarting from the latest written time, whose folder name has at
    most `time_precision` significant digits)."""
    s = case.settings
    entries = {
        "application": "interFoam",
        "startFrom": "latestTime",
        "startTime": 0,
        "stopAt": "endTime",
        "endTime": end,
        "deltaT": case.first_dt,
        "writeControl": "adjustable" if case.fixed_dt is None else "runTime",
        "writeInterval": interval,
        "purgeWrite": 0,
        "writeFormat": "ascii",
        "writePrecision": 10,
        "writeCompression": True,
        "timeFormat": "general",
        "timePrecision": time_precision,
        "runTimeModifiable": False,
        "adjustTimeStep": case.fixed_dt is None,
        "maxCo": s.max_co,
        "maxAlphaCo": s.max_alpha_co,
        "maxDeltaT": s.max_dt,
    }
    if case.tracer:
        entries["functions"] = {
            name.replace(".", "_"): {
                "type": "scalarTransport",
                "libs": ['"libsolverFunctionObjects.so"'],
                "field": name,
                "phase": "alpha.water",
                "phasePhiCompressed": "alphaPhi0.water",
                "bounded01": True,
                "D": 0,
                "nCorr": 0,
                "resetOnStartUp": False,
                "writeControl": "writeTime",
            } for name in TRACERS}
    if case.probes:
        entries.setdefault("functions", {})["probes"] = {
            "type": "probes",
            "libs": ['"libsampling.so"'],
            "writeControl": "timeStep",
            "writeInterval": 1,
            "fields": ["p", "p_rgh"],
            "interpolationScheme": "cellPoint",
            "probeLocations": case.probe_locations(),
        }
    return entries


def write_control(case: DamBreakCase, folder: Path, start: float, end: float, interval: float,
                  time_precision: int = TIME_PRECISION) -> None:
    _write(Path(folder) / "system" / "controlDict", "dictionary",
           control_dict(case, start, end, interval, time_precision))


def _fv_schemes(case: DamBreakCase) -> dict:
    div = {
        "div(rhoPhi,U)": ("Gauss", "linearUpwind", "grad(U)"),
        "div(phi,alpha)": ("Gauss", "vanLeer"),
        "div(phirb,alpha)": ("Gauss", "linear"),
        "div(((rho*nuEff)*dev2(T(grad(U)))))": ("Gauss", "linear"),
    }
    if case.tracer:
        for name in TRACERS:
            div[f"div(phi,{name})"] = ("Gauss", "vanLeer")
    return {
        "ddtSchemes": {"default": "Euler"},
        "gradSchemes": {"default": ("Gauss", "linear")},
        "divSchemes": div,
        "laplacianSchemes": {"default": ("Gauss", "linear", "corrected")},
        "interpolationSchemes": {"default": "linear"},
        "snGradSchemes": {"default": "corrected"},
    }


def _fv_solution(case: DamBreakCase) -> dict:
    """The damBreak tutorial's solvers with 15 MULES limiter iterations (5 in the tutorial) and p_rgh to
    1e-9 (1e-7): measured on a 2400-cell case, that keeps alpha.water in [0, 1] to 2e-8 instead of 4e-5."""
    solvers = {
        '"alpha.water.*"': {"nAlphaCorr": 2, "nAlphaSubCycles": 1, "cAlpha": 1, "MULESCorr": True,
                            "nLimiterIter": 15, "solver": "smoothSolver", "smoother": "symGaussSeidel",
                            "tolerance": 1e-8, "relTol": 0},
        '"pcorr.*"': {"solver": "PCG", "preconditioner": "DIC", "tolerance": 1e-5, "relTol": 0},
        "p_rgh": {"solver": "PCG", "preconditioner": "DIC", "tolerance": 1e-9, "relTol": 0.05},
        "p_rghFinal": {"solver": "PCG", "preconditioner": "DIC", "tolerance": 1e-9, "relTol": 0},
        "U": {"solver": "smoothSolver", "smoother": "symGaussSeidel", "tolerance": 1e-6, "relTol": 0},
    }
    if case.tracer:
        solvers['"tracer.*"'] = {"solver": "smoothSolver", "smoother": "symGaussSeidel", "tolerance": 1e-9,
                                 "relTol": 0}
    return {
        "solvers": solvers,
        "PIMPLE": {"momentumPredictor": False, "nOuterCorrectors": 1, "nCorrectors": 3,
                   "nNonOrthogonalCorrectors": 0},
        "relaxationFactors": {"equations": {'".*"': 1}},
    }


def _scalar_field(values, atmosphere: dict, walls: dict) -> dict:
    internal = float(values) if np.isscalar(values) else np.asarray(values, float)
    return {
        "dimensions": DimensionSet(),
        "internalField": internal,
        "boundaryField": {**{p: dict(walls) for p in ("bed", "leftWall", "rightWall")},
                          "atmosphere": atmosphere, "frontAndBack": {"type": "empty"}},
    }


def write_fields(case: DamBreakCase, folder: Path) -> None:
    """The initial fields in 0/: alpha.water (exact fractions), U = 0, p_rgh = 0, and the tracers."""
    zero = Path(folder) / "0"
    up, down = case.initial_fractions()
    outflow = {"type": "inletOutlet", "inletValue": 0.0, "value": 0.0}
    _write(zero / "alpha.water", "volScalarField",
           _scalar_field(up + down, outflow, {"type": "zeroGradient"}))
    if case.tracer:
        for name, values in zip(TRACERS, (up, down)):
            _write(zero / name, "volScalarField", _scalar_field(values, outflow, {"type": "zeroGradient"}))
    _write(zero / "U", "volVectorField", {
        "dimensions": DimensionSet(length=1, time=-1),
        "internalField": [0.0, 0.0, 0.0],
        "boundaryField": {**{p: {"type": "slip"} for p in ("bed", "leftWall", "rightWall")},
                          "atmosphere": {"type": "pressureInletOutletVelocity", "value": [0.0, 0.0, 0.0]},
                          "frontAndBack": {"type": "empty"}},
    })
    _write(zero / "p_rgh", "volScalarField", {
        "dimensions": DimensionSet(mass=1, length=-1, time=-2),
        "internalField": 0.0,
        "boundaryField": {**{p: {"type": "fixedFluxPressure", "value": 0.0}
                             for p in ("bed", "leftWall", "rightWall")},
                          "atmosphere": {"type": "totalPressure", "p0": ("uniform", 0)},
                          "frontAndBack": {"type": "empty"}},
    })


def _is_time(name: str) -> bool:
    try:
        float(name)
    except ValueError:
        return False
    return True


def _clean(folder: Path) -> None:
    """Remove what an earlier run of a case left in `folder`: time folders, processor folders, the mesh,
    post-processing output and logs (so that startFrom latestTime starts from 0)."""
    if not folder.is_dir():
        return
    for item in folder.iterdir():
        if item.is_dir() and (_is_time(item.name) or item.name.startswith("processor")
                              or item.name == "postProcessing"):
            shutil.rmtree(item)
        elif item.is_file() and item.name.startswith("log."):
            item.unlink()
    shutil.rmtree(folder / "constant" / "polyMesh", ignore_errors=True)


def write_decomposition(case: DamBreakCase, folder: Path) -> None:
    """system/decomposeParDict for case.settings.ranks > 1 (none for one rank): strips across x, as the flow runs
    along x and each rank then holds a stretch of the channel."""
    ranks = case.settings.ranks
    (folder / "system" / "decomposeParDict").unlink(missing_ok=True)
    if ranks > 1:
        _write(folder / "system" / "decomposeParDict", "dictionary", {
            "numberOfSubdomains": ranks, "method": "simple",
            "simpleCoeffs": {"n": [ranks, 1, 1], "delta": 0.001},
        })


def write_case(case: DamBreakCase, folder: str | Path) -> Path:
    """Write the whole case (mesh dictionary, initial fields, physics, numerics, first segment's
    controlDict, decomposeParDict when settings.ranks > 1, and an empty case.foam for ParaView) into `folder`."""
    folder = Path(folder)
    _clean(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _write(folder / "system" / "blockMeshDict", "dictionary", _block_mesh(case))
    write_control(case, folder, *case.segments()[0])
    _write(folder / "system" / "fvSchemes", "dictionary", _fv_schemes(case))
    _write(folder / "system" / "fvSolution", "dictionary", _fv_solution(case))
    write_decomposition(case, folder)
    _write(folder / "constant" / "g", "uniformDimensionedVectorField", {
        "dimensions": DimensionSet(length=1, time=-2), "value": [0.0, -case.g, 0.0]})
    _write(folder / "constant" / "transportProperties", "dictionary", {
        "phases": ["water", "air"],
        "water": {"transportModel": "Newtonian", "nu": WATER["nu"], "rho": WATER["rho"]},
        "air": {"transportModel": "Newtonian", "nu": AIR["nu"], "rho": AIR["rho"]},
        "sigma": SIGMA,
    })
    _write(folder / "constant" / "turbulenceProperties", "dictionary", {"simulationType": "laminar"})
    write_fields(case, folder)
    (folder / "case.foam").touch()
    return folder
