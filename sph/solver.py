"""One run's solver: the initial state, the walls and gate, the force evaluation and the step, made of its parts:
the particles (`sph.state`), the Verlet lists (`sph.lists`), the time integration (`sph.integrate`), the guards
(`sph.guards`) and activity tracking (`sph.activity`)."""
from __future__ import annotations

import math

import numpy as np

from sph import wall_particles
from sph.activity import Activity
from sph.geometry import build_particles
from sph.guards import Guards, min_pair_distance
from sph.integrate import TimeIntegration, _correct, _predict
from sph.kernel import w
from sph.lists import NeighbourLists
from sph.problem import RHO0, Problem, Resolution, resolution
from sph.scheme import Constants, Switches, make_rates, shepard_filter
from sph.state import State
from sph.terms import GAMMA

ACTIVITY_EVERY = 5  # steps between activity updates at the latest (a list rebuild also updates it)


def hydrostatic_density(y, depth, b, g, rho0=RHO0):
    """Tait density under the hydrostatic pressure rho0 g (depth - y): rho = rho0 (1 + P/B)^(1/gamma)."""
    return rho0 * (1.0 + rho0 * g * np.maximum(depth - y, 0.0) / b) ** (1.0 / GAMMA)


def scheme_constants(problem: Problem, res: Resolution, c0: float) -> Constants:
    """The pair terms' constants at the resolution `res`: B = c0^2 rho0 / gamma, eta^2 = eta2_factor h^2, W(dr, h),
    the Lennard-Jones r0 = dr/2 and D = lj_strength g h0 (Monaghan 1994), and the problem's g."""
    s, g, dr, h = problem.settings, problem.g, res.dr, res.h
    return Constants(h=h, mass=res.particle_mass, rho0=RHO0, c0=c0, b=c0**2 * RHO0 / GAMMA, alpha=s.alpha,
                     beta=s.beta, eta2=s.eta2_factor * h**2, tensile_eps=s.tensile_eps,
                     tensile_eps_negative=s.tensile_eps_negative, w_dr=w(dr, h), xsph_eps=s.xsph_eps, lj_r0=0.5 * dr,
                     lj_strength=s.lj_strength * g * problem.geometry.h0, g=g, delta=s.density_diffusion)


def scheme_switches(problem: Problem) -> Switches:
    """The terms the settings ask for (`sph.scheme.Switches`)."""
    s = problem.settings
    particles = s.walls == "particles"
    return Switches(viscosity=s.alpha > 0 or s.beta > 0, tensile=s.tensile and s.tensile_eps > 0,
                    xsph=s.xsph_eps > 0, pairing_fix=s.pairing_fix, tensile_n=s.tensile_n,
                    density_diffusion=s.density_diffusion > 0, time_step_limit=s.dt <= 0,
                    wall_particles=particles, no_slip=particles and s.wall_slip == "no-slip")


class Solver:
    """One run: owns the parts and advances the particle state."""

    def __init__(self, problem: Problem):
        self.problem = problem
        s, geo = problem.settings, problem.geometry
        self.resolution = resolution(problem)
        self.dr, self.h = self.resolution.dr, self.resolution.h
        self.c0 = s.c0_factor * math.sqrt(problem.g * geo.h0)
        self.consts = scheme_constants(problem, self.resolution, self.c0)
        self.switches = scheme_switches(problem)
        self.rates_fn = make_rates(self.switches)
        parts = build_particles(geo, self.dr)
        self.represented = parts.represented
        depth = np.where(parts.body == 0, parts.represented["h0"], parts.represented["h1"])
        self.state = State(parts.x, parts.y, hydrostatic_density(parts.y, depth, self.consts.b, problem.g), parts.body)
        self.gate_mode = "closed" if problem.lift_speed is not None or s.settle else "none"
        self.time = TimeIntegration(s, self.h, self.c0)
        self.lists = NeighbourLists(self.state, geo, self.h, s.activity)
        # half the neighbours of a full support (pi (2h)^2 / dr^2): fewer means a truncated kernel
        bulk = int(0.5 * math.pi * (2.0 * self.h / self.dr) ** 2)
        self.guards = Guards(problem, self.state, self.consts, self.dr, bulk, self.time.where)
        self.activity = Activity(self.state, geo, s, problem.g, self.lists.grid.size)
        self._buf = {k: np.empty(self.state.size) for k in ("ax", "ay", "drho", "xu", "xv", "mu")}
        self.wall = wall_particles.build(geo, self.dr, self.h) if self.switches.wall_particles else wall_particles.none()
        self.interactions = 0  # pairs within 2h, summed over particles and force evaluations

    # --- walls and gate -------------------------------------------------------------------------------------
    def boundary(self, t: float) -> np.ndarray:
        """Lennard-Jones segments at time t: the walls (a backstop with wall particles, `sph.wall_particles`) and
        the gate, which is `closed` (settling), `lifting` (raised at lift_speed from t = 0) or `none`."""
        geo = self.problem.geometry
        walls = geo.walls()
        if self.gate_mode == "none":
            return walls
        lift = (self.problem.lift_speed or 0.0) * t if self.gate_mode == "lifting" else 0.0
        return np.concatenate([walls, geo.gate(lift)])

    def set_gate(self, mode: str):
        self.gate_mode = mode

    # --- one force evaluation ------------------------------------------------------------------------------
    def rates(self, x, y, u, v, rho, walls):
        """Rates at a state, in the solver's buffers (ax, ay, drho, xu, xv, mu), with the Verlet list as it is
        (built here if there is none)."""
        st, lists, b = self.state, self.lists, self._buf
        if lists.built_at is None:
            lists.build(x, y)
        wall, c = self.wall, self.consts
        if self.switches.wall_particles:  # every fluid particle, the still ones too, sets the wall pressure
            wall_particles.extrapolate(x, y, u, v, rho, wall.x, wall.y, wall.pr, wall.p, wall.rho, wall.u, wall.v, wall.rects,
                                       self.h, RHO0, c.b, c.g, self.switches.no_slip)
        self.rates_fn(x, y, u, v, rho, st.n_active, lists.nbr, lists.count, walls, wall, c, b["ax"], b["ay"],
                      b["drho"], b["xu"], b["xv"], b["mu"], st.nnb)
        self.interactions += int(st.nnb[:st.n_active].sum())  # the still have none
        return b["ax"], b["ay"], b["drho"], b["xu"], b["xv"], b["mu"]

    # --- activity tracking ----------------------------------------------------------------------------------
    def start_activity(self):
        """From the release on, only particles a disturbance can have reached are integrated (`sph.activity`)."""
        if self.activity.on:
            self.activity.start(self.time.t)
            self.lists.sorted_prefix = None  # the still particles are not in cell order yet
            self.lists.reorder()  # active first, and lists for them only

    # --- the step -------------------------------------------------------------------------------------------
    def advance(self, t_stop: float) -> float:
        """One predictor-corrector step (`sph.integrate`), shortened so as not to pass t_stop. Returns the step
        taken. A stale Verlet list at the step start reorders the particles (`NeighbourLists.reorder`); one
        stale at the half step is rebuilt in place. With activity tracking, the active set is updated at each
        reordering and every ACTIVITY_EVERY steps, and a particle activated then gets its list at once."""
        st, lists, clock = self.state, self.lists, self.time
        # a list that would not last through this step (judged by the last step's length) is rebuilt now, with
        # the particles reordered, rather than at the half step
        reach = lists.bound(st.x, st.y, lists.moved, lists.reach, 2.0 * lists.step_length)
        stale = reach == math.inf
        if (self.activity.on and st.n_active < st.size and (stale or clock.step % ACTIVITY_EVERY == 0)
                and self.activity.update(clock.t)):
            stale = True
        if stale:
            lists.reorder()
            reach = 0.0
        x, y, u, v, rho, half, own = st.x, st.y, st.u, st.v, st.rho, st.half, st.own
        ax, ay, dr_, xu, xv, mu = self.rates(x, y, u, v, rho, self.boundary(clock.t))
        dt_raw = clock.time_step(*own(ax, ay, mu))
        lands = dt_raw >= t_stop - clock.t
        dt = t_stop - clock.t if lands else dt_raw
        hd = 0.5 * dt
        moved, step_h = _predict(*own(x, y, u, v, rho, xu, xv, ax, ay, dr_), hd, *own(*half), *own(*lists.origin()))
        reach_h = lists.bound(half[0], half[1], moved, reach + 2.0 * step_h)
        if reach_h == math.inf:  # rebuilt in place at the half step: the old list's bound no longer applies
            lists.build(half[0], half[1])
            reach, reach_h = math.inf, 0.0
        ax, ay, dr_, xu, xv, _ = self.rates(*half, self.boundary(clock.t + hd))
        lists.moved, step, bad, dev = _correct(*own(x, y, u, v, rho, xu, xv, ax, ay, dr_), hd,
                                               *own(*lists.origin()), *self.guards.args())
        # each particle moved at most `step` from the step start and step_h + step from the half step
        lists.reach = min(reach + 2.0 * step, reach_h + 2.0 * (step_h + step))
        lists.step_length = step
        clock.step += 1
        self.activity.active_steps += st.n_active
        every = self.problem.settings.shepard_every
        if every and clock.step % every == 0:
            bad, dev = self._shepard()
        clock.t = t_stop if lands else clock.t + dt  # land exactly on output and sample times
        self.guards.judge(bad, dev)
        return dt

    def _shepard(self) -> tuple[int, float]:
        """The Shepard density filter (`sph.scheme.shepard_filter`) on a list that still holds every pair, and the
        guards' verdict on the filtered density."""
        st, lists = self.state, self.lists
        lists.reach = lists.bound(st.x, st.y, lists.moved, lists.reach)
        if lists.reach == math.inf:
            lists.reorder()
        rho, out = st.rho, self._buf["drho"]  # free until the next evaluation
        shepard_filter(st.x, st.y, rho, st.active, lists.nbr, lists.count, self.wall, self.h, self.consts.mass, out)
        st.rho, self._buf["drho"] = out, rho
        return self.guards.first_bad()

    def check_invariants(self):
        """The guards' bounds at an output or sample step (`Guards.check_invariants`), on the Verlet list."""
        lists, clock, st = self.lists, self.time, self.state
        if lists.built_at is None:
            lists.build(st.x, st.y)
        closest = min_pair_distance(st.x, st.y, lists.nbr, lists.count, st.nnb, self.guards.bulk)
        self.guards.check_invariants(self.boundary(clock.t), closest, self.gate_mode, clock.dt_min, clock.dt_first)

    # --- phases ---------------------------------------------------------------------------------------------
    def settle(self) -> dict:
        """Relax with the gate closed until the RMS speed is below tol * sqrt(g h0), then zero the velocities.

        Velocities are damped as v <- v exp(-dt / tau) with tau = 2 h0 / c0 (an acoustic transit), which removes
        the start-up pressure waves of the hydrostatic lattice within a few transits."""
        geo, s, st, clock = self.problem.geometry, self.problem.settings, self.state, self.time
        c_long = math.sqrt(self.problem.g * geo.h0)
        t_max = s.settle_max_time or 3.0 * geo.h0 / c_long
        t_min = min(2.0 * geo.h0 / c_long, t_max)
        tau = 2.0 * geo.h0 / self.c0
        rms = 0.0
        while clock.t < t_max:
            dt = self.advance(t_max)
            damping = math.exp(-dt / tau)
            st.u *= damping
            st.v *= damping
            rms = float(np.sqrt(np.mean(st.u**2 + st.v**2)))
            if clock.t >= t_min and rms < s.settle_speed_tol * c_long:
                break
        self.guards.check_gate_sides()
        info = {"settle_time_s": clock.t, "settle_steps": clock.step, "residual_rms_speed": rms,
                "residual_over_sqrt_gh0": rms / c_long}
        st.u[:] = 0.0
        st.v[:] = 0.0
        clock.restart()
        return info

    def pressure(self) -> np.ndarray:
        """Tait pressure P = B ((rho / rho0)^gamma - 1) of every particle."""
        return self.consts.b * ((self.state.rho / RHO0) ** GAMMA - 1.0)

    # --- checkpoints ----------------------------------------------------------------------------------------
    def checkpoint_arrays(self) -> dict:
        """Every part's checkpoint arrays and scalars (`sph.record.Recorder.save`)."""
        parts = (self.state, self.lists, self.time, self.guards, self.activity)
        return {"interactions": self.interactions, **{k: v for p in parts for k, v in p.checkpoint_arrays().items()}}

    def restore(self, data: dict):
        """Every part from a checkpoint (`checkpoint_arrays`): the particles first, then the list built where it
        was, then the rest."""
        self.state.restore(data, self.activity.on)
        self.lists.restore(data)
        if self.activity.on:
            self.state.sync_still()
        for part in (self.time, self.guards, self.activity):
            part.restore(data)
        self.interactions = int(data["interactions"])
