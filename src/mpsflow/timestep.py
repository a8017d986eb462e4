"""The semi-implicit MPS time step (docs/method.md §4) as a short list of named physical stages.

    step():
        (moving walls: their velocity for the step)                           eq. (24)
        build_neighbours()                  one cell list + neighbour list per step, at r^n
        viscosity_and_gravity()             V* = V^n + dt (nu lap V + g)          eq. (11)
        predict_positions()                 r* = r^n + dt V*, walls to d(t^{n+1}),
                                            collisions                        eq. (12), (24)
        number_density_and_free_surface()   n*, surface test                      eq. (4), (8)-(10)
        solve_pressure()                    PPE with the mixed source             eq. (13)
        correct_velocity_and_position()     V^{n+1} (+ stabilisation), r^{n+1}    eq. (14), (15), (40)
        shift_particles()                   (method.shifting) r^{n+1} += δr        eq. (37), (38)
        remove_escaped_particles()          leave the domain -> out of the computation
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from . import models, threads
from .config import Case
from .geometry import Domain
from .neighbours import CellGrid
from .lattice import LatticeConstants, lattice_constants
from .operators import LAP_HL, Correction, PpeRow
from .particles import FLUID, GHOST, ParticleSet

STAGES = ("neighbours", "viscosity", "predict", "number_density", "ppe_assemble", "ppe_solve",
          "correct", "shift", "escape")


@dataclass
class StepStats:
    """What one step reports (also the last step's values in ``Simulation.last``)."""

    step: int = 0
    time: float = 0.0
    ppe_iterations: int = 0
    ppe_residual: float = 0.0
    max_speed: float = 0.0
    courant: float = 0.0
    surface_particles: int = 0
    lost_particles: int = 0
    neighbour_rebuilds: int = 0
    neighbour_list_reused: bool = False  # this step ran on an earlier step's list (Verlet reuse)
    projection_passes: int = 0  # t = 0 only: the passes of eq. (53) (method.initial_pressure = "projected")


@dataclass
class Parameters:
    """Numbers the kernels need, derived once from a case."""

    dim: int
    l0: float
    dt: float
    rho: float
    nu: float
    gravity: tuple
    re_n: float  # [m]
    re_lap: float  # [m]
    consts: LatticeConstants
    gamma: float
    low: float
    high: float
    alpha_f0: float
    tol: float
    max_iter: int
    clip: bool
    collision: bool
    collision_dist: float  # [m]
    restitution: float
    courant_max: float
    reorder_interval: int
    gradient_form: int  # the kernels' codes of the models (mpsflow.models): method.pressure_gradient
    matrix_dtype: str = "float32"  # storage of the PPE off-diagonal entries
    solver: str = "mg_cg"  # mg_cg, jacobi_cg or cg
    mg_particle_level: str = "additive"  # additive or v_cycle (solver mg_cg)
    solve_surface: bool = False  # method.free_surface = "mirror": surface particles' pressure solved
    divergence_form: int = 0  # method.divergence
    source_form: int = 0  # method.source
    laplacian_form: int = 0  # method.laplacian
    insulate_dry_walls: bool = False  # method.dry_walls = "insulated": eq. (54)
    shifting: bool = False  # method.shifting = "fickian": eqs. (37), (38) after the correction
    shifting_coef: float = 0.0  # A l0 dt of eq. (37) [m s]
    shifting_cap: float = 0.0  # the largest shift [m]
    ds_dist: float = 0.0  # method.dynamic_stabilisation: d of eq. (40) [m]; 0: off
    repulsion_memory: float = 0.0  # alpha of eq. (41); 0: the paper's (5)
    sound_speed: float = 0.0  # c of eq. (51) [m/s]; 0: incompressible (the paper's)
    bulk_viscosity: float = 0.0  # nu_b of eq. (52) [m^2/s]; 0: none
    initial_projection: bool = False  # method.initial_pressure = "projected": eq. (53) at t = 0

    @property
    def precondition(self) -> bool:
        """Jacobi preconditioner in :func:`mpsflow.pressure.solve_pcg` (solver 'jacobi_cg')."""
        return self.solver == "jacobi_cg"

    @property
    def compressibility(self) -> float:
        """1 / (c dt)^2 of eq. (51), the PPE's compressibility term [1/m^2], 1 / (dt (c^2 dt + nu_b))
        with the bulk viscosity (eq. 52); 0: incompressible."""
        if self.sound_speed <= 0.0:
            return 0.0
        return 1.0 / (self.dt * (self.sound_speed ** 2 * self.dt + self.bulk_viscosity))

    @property
    def bulk_relaxation(self) -> float:
        """w of eq. (52): the remembered pressure moves by w (P - P~) a step, c^2 dt / (c^2 dt + nu_b);
        0: no bulk viscosity (eq. 51 takes the last pressure)."""
        if self.sound_speed <= 0.0 or self.bulk_viscosity <= 0.0:
            return 0.0
        c2dt = self.sound_speed ** 2 * self.dt
        return c2dt / (c2dt + self.bulk_viscosity)

    @property
    def d_over_n0(self) -> float:
        return self.dim / self.consts.n0

    @property
    def lap_coef(self) -> float:
        return 2.0 * self.dim / (self.consts.n0_lap * self.consts.lam)

    @property
    def ppe_lap_coef(self) -> float:
        """c of the PPE matrix: 2D/(n0 λ) of eq. (6), or the higher-order Laplacian's 2D/Σ K r² (33)."""
        return self.consts.hl_coef if self.laplacian_form == LAP_HL else self.lap_coef

    @property
    def ppe_n0_lap(self) -> float:
        """The lattice's Σ of the PPE matrix's kernel (the mirror surface's fill, eq. 6 or 33)."""
        return self.consts.n0_hl if self.laplacian_form == LAP_HL else self.consts.n0_lap

    def ppe_row(self, **changes) -> PpeRow:
        """The PPE row's parameter record (:data:`mpsflow.operators.PpeRow`), ``changes`` replaced."""
        row = PpeRow(re=float(self.re_n), d_over_n0=float(self.d_over_n0), n0=float(self.consts.n0),
                     gamma=float(self.gamma), rho=float(self.rho), dt=float(self.dt), re_lap=float(self.re_lap),
                     lap_coef=float(self.ppe_lap_coef), n0_lap=float(self.ppe_n0_lap),
                     div_form=int(self.divergence_form), dim=int(self.dim), src_form=int(self.source_form),
                     lap_form=int(self.laplacian_form), compress=float(self.compressibility),
                     insulate_dry_walls=bool(self.insulate_dry_walls))
        return row._replace(**changes) if changes else row

    def correction(self, **changes) -> Correction:
        """The velocity correction's parameter record (:data:`mpsflow.operators.Correction`),
        ``changes`` replaced (a test's dt = 1, rho = -1 gives V = <grad P>)."""
        rec = Correction(re=float(self.re_n), d_over_n0=float(self.d_over_n0), form=int(self.gradient_form),
                         n0=float(self.consts.n0), dim=int(self.dim), dt=float(self.dt), rho=float(self.rho),
                         ds_dist=float(self.ds_dist), alpha=float(self.repulsion_memory))
        return rec._replace(**changes) if changes else rec

    @property
    def skin(self) -> float:
        return 2.0 * self.courant_max * self.l0

    @property
    def search_radius(self) -> float:
        """The largest neighbour-search radius: the cell width of the grid."""
        return self.list_radius(self.skin)

    def list_radius(self, skin: float) -> float:
        """Radius of a neighbour list with this skin: the largest operator radius + skin."""
        return max(self.re_n, self.re_lap) + skin

    def skin_for(self, max_speed: float, floor: bool = True) -> float:
        """The skin of this step's list, from the largest speed of the step before: 2.5 |V|max dt
        + 0.05 l0 (the relative motion of two particles during the step, 2 |V*| dt, with room for
        V* to grow by a quarter), at least 0.1 l0 (``floor``) and at most the cell grid's
        2 C_max l0. A particle that moves farther triggers the rebuild at r*."""
        need = 2.5 * max_speed * self.dt + 0.05 * self.l0
        return min(self.skin, max(0.1 * self.l0, need) if floor else need)

    @classmethod
    def from_case(cls, case: Case) -> "Parameters":
        dim, l0, m = case.dim, case.l0, case.method
        re_n, re_lap = m["re_number_density"] * l0, m["re_laplacian"] * l0
        consts = lattice_constants(dim, l0, re_n, re_lap, case.data["case"]["fluid_lattice"])
        g = list(case.physics["gravity"]) + [0.0] * (3 - dim)
        return cls(
            dim=dim, l0=l0, dt=case.time["dt"], rho=case.physics["density"],
            nu=case.physics["viscosity"], gravity=tuple(g), re_n=re_n, re_lap=re_lap, consts=consts,
            gamma=m["gamma"], low=m["surface_low"], high=m["surface_high"],
            alpha_f0=m["surface_alpha"] * consts.f0, tol=m["tolerance"], max_iter=m["max_iterations"],
            clip=m["clip_negative_pressure"],
            collision=m["collision"], collision_dist=m["collision_distance"] * l0,
            restitution=m["restitution"], courant_max=m["courant_max"],
            reorder_interval=m["reorder_interval"],
            gradient_form=models.code("pressure_gradient", m["pressure_gradient"]),
            matrix_dtype=m["matrix_precision"], solver=m["solver"],
            mg_particle_level=m["multigrid_particle_level"], solve_surface=m["free_surface"] == "mirror",
            divergence_form=models.code("divergence", m["divergence"]), source_form=models.code("source", m["source"]),
            laplacian_form=models.code("laplacian", m["laplacian"]),
            insulate_dry_walls=m["dry_walls"] == "insulated",
            shifting=m["shifting"] == "fickian", shifting_coef=m["shifting_coefficient"] * l0 * case.time["dt"],
            shifting_cap=m["shifting_cap"] * l0,
            ds_dist=m["ds_distance"] * l0 if m["dynamic_stabilisation"] else 0.0,
            repulsion_memory=m["repulsion_memory"], sound_speed=m["sound_speed"], bulk_viscosity=m["bulk_viscosity"],
            initial_projection=m["initial_pressure"] == "projected",
        )


@dataclass
class Simulation:
    """A run in memory: particles, parameters, the backend and per-step statistics."""

    case: Case
    particles: ParticleSet
    domain: Domain
    backend: object = None
    params: Parameters = None
    step_count: int = 0
    time: float = 0.0
    last: StepStats = field(default_factory=StepStats)
    skin: float = 0.0  # the current neighbour list's skin (Parameters.skin_for); 0: no list yet
    lost_at_build: int = 0  # lost particles when the list was built
    reordered_at: int = 0  # step of the last reordering by cell
    walls_built_at: float = 0.0  # the time the moving walls stood where the neighbour list was built
    stage_seconds: dict = field(default_factory=lambda: {s: 0.0 for s in STAGES})

    def __post_init__(self):
        from .motion import WallMotions

        if self.params is None:
            self.params = Parameters.from_case(self.case)
        self.motions = WallMotions(self.case)  # prescribed wall motion (docs/method.md §6)
        self.walls = None  # this step's (shift, velocity) of the bodies, when some move
        self.projection_steps: list[float] = []  # eq. (53): each pass's w (method.initial_pressure = "projected")
        if self.backend is None:
            from .backends import make_backend

            self.backend = make_backend("cpu")
        if models.needs(self.case.method, models.WALL_NORMALS) and self.particles.normal is None:  # eqs. (46), (47);
            # a checkpoint carries them
            from .normals import rigid_groups, solid_normals

            p = self.particles
            p.normal = solid_normals(p.pos, p.ptype, p.body, rigid_groups(self.motions.motions), self.params.l0,
                                     self.params.re_n)
        self.grid = CellGrid.cover(self.domain.lo, self.domain.hi, self.params.search_radius)
        self.state = self.backend.upload(self.particles, self.params, self.grid, self.domain)

    # ------------------------------------------------------------------ the step
    def step(self) -> StepStats:
        """Advance one time step dt; returns its statistics."""
        st = StepStats(step=self.step_count + 1, time=(self.step_count + 1) * self.params.dt)
        if self.backend.name == "cpu":
            threads.SHARE.adapt()  # share the cores with other stepping runs
        if self.motions.moving:  # docs/method.md §6: the walls move with their step's velocity
            self.walls = self.motions.step(self.step_count * self.params.dt, st.time)
            self.backend.set_wall_velocity(self.state, self.walls)
        self._timed("neighbours", self.build_neighbours, st)
        self._timed("viscosity", self.viscosity_and_gravity)
        self._timed("predict", self.predict_positions, st)
        self._timed("number_density", self.number_density_and_free_surface)
        self._timed("ppe_assemble", self.assemble_pressure_equation)
        self._timed("ppe_solve", self.solve_pressure, st)
        self._timed("correct", self.correct_velocity_and_position, st)
        if self.params.shifting:
            self._timed("shift", self.shift_particles)
        self._timed("escape", self.remove_escaped_particles, st)
        self.step_count += 1
        self.time = st.time
        self.last = st
        return st

    def build_neighbours(self, st: StepStats = None):
        """One cell list and neighbour list at r^n, kept for later steps while it stays valid
        (Verlet): every particle has moved less than half the skin since it was built, with this
        step's motion included. Reordering by cell at the first build ``reorder_interval`` or more
        steps after the last one."""
        p = self.params
        fresh = self.step_count > 0 and self.last.step == self.step_count  # else: start or resume
        speed = self.last.max_speed if fresh else self._initial_speed()
        t_now = self.step_count * p.dt
        if self.walls is not None:  # moving walls: their speed this step, their travel since the build
            speed = max(speed, float(np.sqrt((self.walls[1] ** 2).sum(axis=1)).max()))
        if fresh and self.skin > 0.0 and self.last.lost_particles == self.lost_at_build:
            drift = max(self.backend.drift_since_build(self.state), self._wall_travel(t_now))
            if drift + 0.5 * p.skin_for(speed, floor=False) <= 0.5 * self.skin:
                if st is not None:
                    st.neighbour_list_reused = True
                return
        reorder = p.reorder_interval > 0 and (not fresh or self.step_count - self.reordered_at >= p.reorder_interval)
        if reorder:
            self.reordered_at = self.step_count
        self.skin = p.skin_for(speed)
        self.lost_at_build = self.last.lost_particles if fresh else int((self.particles.ptype == GHOST).sum())
        self.walls_built_at = t_now
        self.backend.build_neighbours(self.state, reorder=reorder, radius=p.list_radius(self.skin))

    def list_state(self) -> tuple[dict, np.ndarray | None]:
        """What the next steps' neighbour list depends on, for a checkpoint: the list's skin, the
        last reordering, the lost count at its build, the last step's statistics (JSON), and the
        positions it was built at (None before the first step)."""
        meta = {"skin": self.skin, "reordered_at": self.reordered_at, "lost_at_build": self.lost_at_build,
                "walls_built_at": self.walls_built_at, "last": dataclasses.asdict(self.last)}
        return meta, (self.backend.build_positions(self.state) if self.skin > 0.0 else None)

    def restore_list_state(self, meta: dict, pos_build: np.ndarray | None) -> None:
        """Continue from :meth:`list_state`: the same list rebuilt at the same positions (same
        particle order, same cells, same rows), so a resumed run steps bit for bit like the run
        that wrote the checkpoint."""
        self.skin, self.reordered_at = float(meta["skin"]), int(meta["reordered_at"])
        self.lost_at_build = int(meta["lost_at_build"])
        self.walls_built_at = float(meta.get("walls_built_at", 0.0))
        self.last = StepStats(**meta["last"])
        if self.skin > 0.0 and pos_build is not None:
            self.backend.rebuild_at(self.state, pos_build, self.params.list_radius(self.skin))

    def viscosity_and_gravity(self):
        self.backend.viscosity_and_gravity(self.state)

    def predict_positions(self, st: StepStats):
        moved = self.backend.predict_positions(self.state, walls=self.walls)
        if self.walls is not None:
            moved = max(moved, self._wall_travel(st.time))
        if 2.0 * moved > self.skin:  # a particle outran the neighbour list's skin since its build
            p = self.params
            self.skin = p.skin
            self.walls_built_at = st.time
            self.backend.build_neighbours(self.state, reorder=False, at_star=True, radius=p.list_radius(self.skin))
            st.neighbour_rebuilds += 1

    def number_density_and_free_surface(self):
        self.backend.number_density_and_free_surface(self.state)

    def assemble_pressure_equation(self):
        self.backend.assemble_pressure_equation(self.state)

    def solve_pressure(self, st: StepStats):
        st.ppe_iterations, st.ppe_residual = self.backend.solve_pressure(self.state)
        if self.params.bulk_relaxation > 0.0:  # eq. (52): the remembered pressure follows
            self.backend.relax_pressure_memory(self.state)

    def correct_velocity_and_position(self, st: StepStats):
        st.max_speed, st.surface_particles = self.backend.correct_velocity_and_position(self.state, walls=self.walls)
        st.courant = st.max_speed * self.params.dt / self.params.l0

    def shift_particles(self):
        self.backend.shift_particles(self.state)

    def remove_escaped_particles(self, st: StepStats):
        offset = self.motions.displacement(st.time)[0] if self.walls is not None else None  # the tank's
        st.lost_particles = self.backend.remove_escaped_particles(self.state, offset=offset)

    # ------------------------------------------------------------------ helpers
    def _wall_travel(self, t: float) -> float:
        """Largest distance a moving wall has travelled between the neighbour list's build and t."""
        if not self.motions.moving:
            return 0.0
        d = self.motions.displacement(t) - self.motions.displacement(self.walls_built_at)
        return float(np.sqrt((d ** 2).sum(axis=1)).max())

    def _initial_speed(self) -> float:
        """Largest fluid speed of the particles the run starts from (host copy)."""
        p = self.particles
        fl = p.ptype == FLUID
        return float(np.sqrt((p.vel[:, fl] ** 2).sum(axis=0)).max()) if fl.any() else 0.0

    def _timed(self, name, fn, *args):
        """Run a stage and add its wall time, the device synchronised at its end (CUDA launches
        are asynchronous: unsynchronised, a stage's work would be charged to the next one that waits)."""
        t0 = time.perf_counter()
        fn(*args)
        self.backend.synchronize()
        self.stage_seconds[name] += time.perf_counter() - t0

    def fetch(self) -> ParticleSet:
        """The particles on the host (a copy for the CUDA backend, the live arrays on the CPU)."""
        return self.backend.download(self.state)

    def initialise_pressure(self) -> StepStats:
        """The state at t = 0: number density and surface flags at r^0, and the pressure the
        flow starts with, so that output 0 and probe row 0 carry it (docs/method.md, "The
        pressure at t = 0"): the first step's PPE, eq. (11)-(13) from V^0 and r^0 with nothing
        moved, with its divergence source alone (gamma = 0) and no compressibility (eq. 51): the
        t = 0+ pressure of the incompressible fluid (hydrostatic in still water, the potential-flow field of a released
        column). With ``method.initial_pressure = "projected"``, that pressure is then made
        consistent with the step's gradient (eq. 53). Returns the solves' statistics (iterations
        summed over the passes)."""
        st = StepStats(step=0, time=self.time)
        s = self.state
        self.backend.initial_state(s)
        self.backend.viscosity_and_gravity(s)
        self.backend.predict_positions(s)
        self.backend.number_density_and_free_surface(s)
        params, s.params = s.params, dataclasses.replace(s.params, gamma=0.0, sound_speed=0.0, bulk_viscosity=0.0)
        try:
            self.backend.assemble_pressure_equation(s)
            st.ppe_iterations, st.ppe_residual = self.backend.solve_pressure(s)
            if params.initial_projection:
                self._project_initial_pressure(st)
        finally:
            s.params = params
        self.backend.number_density_and_free_surface(s, at_star=False)  # flags at r^0 again
        self.backend.remember_pressure(s)  # eq. (41)'s P~ starts at the t = 0 pressure
        return st

    PROJECTION_TOLERANCE = 1e-3  # eq. (53): passes stop once the pass changes P by <= this |P| ...
    PROJECTION_PASSES = 40  # ... or after this many

    def _project_initial_pressure(self, st: StepStats):
        """docs/method.md eq. (53): passes P <- P + w dP, <lap dP> = (rho/dt) <div (V* - dt/rho <grad P>)>
        (the divergence source alone, nothing moved, dP not clipped), w in (0, 1] the step that
        leaves the least divergence (a second assembly at P + dP; the PPE's Laplacian can
        overshoot the divergence of the gradient, as on the close-packed lattice), until the velocity the
        step's gradient leaves has no divergence left for the next solve to take out. Runs inside
        :meth:`initialise_pressure`'s parameters (gamma = 0, no compressibility)."""
        s, be = self.state, self.backend
        self.projection_steps = []
        unclipped = dataclasses.replace(s.params, clip=False)
        clipped = s.params

        def divergence_source(pressure):
            """The PPE source of V* - dt/rho <grad P> (and its matrix) for ``pressure``."""
            be.pressure_from_host(s, pressure)
            be.remember_pressure(s)  # eq. (41)'s gradient reads P~ = P
            be.correct_predicted_velocity(s)
            try:
                be.assemble_pressure_equation(s)
            finally:
                be.restore_predicted_velocity(s)
            return be.source_to_host(s)

        for _ in range(self.PROJECTION_PASSES):
            before = be.pressure_to_host(s)
            s.params = unclipped
            try:
                b0 = divergence_source(before)
                be.pressure_from_host(s, np.zeros_like(before))
                it, st.ppe_residual = be.solve_pressure(s)
                change = be.pressure_to_host(s)
                db = divergence_source(before + change) - b0
            finally:
                s.params = clipped
            st.ppe_iterations += it
            st.projection_passes += 1
            w = 1.0 if not np.any(db) else float(np.clip(-np.dot(b0, db) / np.dot(db, db), 0.0, 1.0))
            self.projection_steps.append(w)
            be.pressure_from_host(s, before + w * change)
            be.clip_pressure(s)
            # converged once the pressure itself stops changing (a correction the clipping takes
            # back, where the consistent pressure would be negative, is no change)
            if np.linalg.norm(be.pressure_to_host(s) - before) <= self.PROJECTION_TOLERANCE * np.linalg.norm(before):
                break
