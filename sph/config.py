"""Numerical settings of the WCSPH solver, with the reference study's values as defaults.

Jian et al. (2015), section 2: cubic spline kernel with h = 1.0-1.3 dr, Monaghan (1994) artificial
viscosity alpha = 0.02, beta = 0, eta^2 = 0.01 h^2, Monaghan (2000) tensile term 0.01 with n = 4, Tait
equation of state gamma = 7, XSPH epsilon = 0.5, Shepard filter every 40 steps, Lennard-Jones walls.
Each field's metadata gives its unit and meaning; the harness exposes these fields as the `[sph]` table
of a scene file, so this dataclass is the one documented table of SPH defaults.
"""
from dataclasses import dataclass, field

BACKENDS = ("cpu", "cuda")
WALLS = ("lennard-jones", "particles")
WALL_SLIPS = ("free-slip", "no-slip")


def _f(default, unit, doc, **limits):
    return field(default=default, metadata={"unit": unit, "doc": doc, **limits})


@dataclass(frozen=True)
class SPHSettings:
    dr: float = _f(0.0, "m", "initial particle spacing; 0 = h0/20", ge=0.0)
    h_factor: float = _f(1.3, "-", "smoothing length h = h_factor * dr (study: 1.0-1.3)", ge=1.0, le=1.3)
    dt: float = _f(0.0, "s", "fixed time step (the study's); 0 = adaptive from CFL, force and viscous limits", ge=0.0)
    cfl: float = _f(0.2, "-", "Courant factor of the adaptive time step", gt=0.0, le=1.0)
    c0_factor: float = _f(20.0, "-", "c0 = c0_factor * sqrt(g h0) = 10 x the Ritter front speed 2 sqrt(g h0): "
                          "density varies by about (v/c0)^2 = 1 %", gt=0.0)
    alpha: float = _f(0.02, "-", "artificial viscosity alpha (Monaghan 1994; study: 0.02)", ge=0.0)
    beta: float = _f(0.0, "-", "artificial viscosity beta", ge=0.0)
    eta2_factor: float = _f(0.01, "-", "eta^2 = eta2_factor * h^2 in mu_ij", gt=0.0)
    tensile: bool = _f(True, "-", "Monaghan (2000) tensile-instability term on/off")
    tensile_eps: float = _f(0.01, "-", "tensile term coefficient", ge=0.0)
    tensile_eps_negative: float = _f(0.01, "-", "tensile term coefficient where a pressure is negative (Monaghan "
                                     "2000 uses 0.2; measured here it adds 2 % energy and 18 % density spread on a "
                                     "wet bed, so the study's 0.01 is kept)", ge=0.0)
    tensile_n: int = _f(4, "-", "tensile term exponent n in (W_ij/W(dr))^n (unrolled at compile time)", ge=1, le=16)
    density_diffusion: float = _f(0.0, "-", "delta of the delta-SPH density diffusion term (Molteni & Colagrossi "
                                  "2009, hydrostatic part removed as in Fourtakas et al. 2019); 0 = off, as in the "
                                  "study; 0.1 is the usual value", ge=0.0, le=1.0)
    xsph_eps: float = _f(0.5, "-", "XSPH epsilon (0 = plain position update)", ge=0.0, le=1.0)
    pairing_fix: bool = _f(True, "-", "Thomas & Couchman (1992) kernel gradient (dW/dr held at q = 2/3 below it): "
                           "our one departure from the study; off, pairs settle 0.004 dr apart in a wall corner")
    shepard_every: int = _f(40, "steps", "Shepard density filter period; 0 = off", ge=0)
    walls: str = _f("lennard-jones", "-", "wall model of the bed and end walls: 'lennard-jones' (the study's repulsive "
                    "segments) or 'particles' (layers of fixed particles with the pressure extrapolated from the "
                    "fluid, Adami et al. 2012; sph/wall_particles.py); the gate is a Lennard-Jones segment in both",
                    choices=WALLS)
    wall_slip: str = _f("free-slip", "-", "with walls = 'particles': 'free-slip' (no viscous term with the walls, the "
                        "study's frictionless bed) or 'no-slip' (the artificial viscosity against the mirrored fluid "
                        "velocity)", choices=WALL_SLIPS)
    lj_strength: float = _f(5.0, "g h0", "Lennard-Jones strength D in units of g*h0 (Monaghan 1994: D ~ 5 g H)", gt=0.0)
    settle: bool = _f(False, "-", "settle with the gate closed before release, until the kinetic energy is small")
    settle_max_time: float = _f(0.0, "s", "longest settling phase; 0 = 3 * h0 / c_long (c_long = sqrt(g h0))", ge=0.0)
    settle_speed_tol: float = _f(0.01, "sqrt(g h0)", "settling ends when the RMS speed falls below this", gt=0.0)
    density_bound: float = _f(0.25, "-", "guard: the run fails when |rho/rho0 - 1| of a particle with at least half "
                              "a full kernel of neighbours exceeds this (a wall impact gives v/c0 ~ 0.1 for a moment)",
                              gt=0.0, le=1.0)
    dt_collapse: float = _f(1e-3, "-", "guard: the run fails when dt falls below this fraction of its first value", gt=0.0, lt=1.0)
    energy_tolerance: float = _f(0.01, "E_pot0", "guard: the run fails when the total energy rises by more than "
                                 "this share of the initial potential energy", gt=0.0)
    clumping_bound: float = _f(0.01, "dr", "guard: the run fails when two particles in the bulk (at least half a full "
                               "set of neighbours) come closer than this",
                               ge=0.0, lt=1.0)
    activity: bool = _f(False, "-", "simulate only what moves: a particle is integrated once a long wave from the gate "
                        "can have reached it or it comes within a margin of moving water; still ones act as neighbours "
                        "with their hydrostatic state (sph/activity.py)")
    activity_speed: float = _f(0.05, "sqrt(g h0)", "activity: columns whose depth-averaged u exceeds this in "
                               "magnitude count as moving water (the lattice's start-up noise averages out over a "
                               "column)", gt=0.0)
    activity_margin: float = _f(1.0, "h0", "activity: the long-wave reach from the gate and the extent of the moving "
                                "water are widened by this", ge=0.0)
    backend: str = _f("cpu", "-", "where the steps run: 'cpu' (Numba threads) or 'cuda' (one NVIDIA GPU through "
                      "numba-cuda, float64, the same scheme; sph/cuda); a checkpoint of either resumes on either",
                      choices=BACKENDS)
    threads: int = _f(0, "-", "Numba threads; 0 = all available", ge=0, le=4096)
    checkpoint_every_s: float = _f(300.0, "s (wall)", "checkpoint interval in wall-clock seconds; 0 = none", ge=0.0)
    vtk: bool = _f(True, "-", "write VTK frames with a .pvd index beside the .npz frames")

    def __post_init__(self):
        for key, allowed in (("backend", BACKENDS), ("walls", WALLS), ("wall_slip", WALL_SLIPS)):
            if getattr(self, key) not in allowed:
                raise ValueError(f"sph.{key} = {getattr(self, key)!r} is not one of "
                                 + ", ".join(repr(b) for b in allowed))

    def spacing(self, h0: float) -> float:
        """The particle spacing a run uses: `dr`, or h0 / 20 when dr = 0 (the one place of that default)."""
        return self.dr or h0 / 20



def backend_refusals(settings: SPHSettings) -> list[tuple[str, object, str]]:
    """(key, value, why) of each setting that the chosen backend cannot run: the CUDA backend integrates every
    particle from the release on, so activity tracking and settling behind the gate are the CPU backend's only,
    and so are wall particles."""
    if settings.backend != "cuda":
        return []
    out = [(f"sph.{key}", True, "runs on the CPU backend only (sph.backend = 'cpu'), not on 'cuda'")
           for key in ("activity", "settle") if getattr(settings, key)]
    if settings.walls != "lennard-jones":
        out.append(("sph.walls", settings.walls, "the CUDA backend has the Lennard-Jones walls only"))
    return out
