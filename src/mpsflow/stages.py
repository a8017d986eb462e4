"""The stages the time step calls on a backend, written once for the CPU and CUDA.

Each stage launches the same per-particle loop by name on the state's arrays (the same names in
both backends' states: ``pos``, ``vel``, ``pressure``, ``pmem``, ``ndens``, ``ptype``, ``surface``,
``normal``, ``pos_star``, ``vel_star``, ``vel_tmp``, ``bc``, ``b``, ...): a backend gives
:meth:`StageSequence.launch` (a ``prange`` loop of :mod:`mpsflow.backend_cpu`, or its CUDA kernel
``k_<name>`` of :mod:`mpsflow.backend_cuda`), the neighbour list's entries, the moving walls'
positions and the fluid's statistics. The stages whose work differs between the devices (the
neighbour search, the prediction's collisions, the pressure solve, the escape test) are each
backend's own.
"""

from __future__ import annotations

#: The per-particle loops the shared stages launch by name: the CPU's ``prange`` loop ``name`` of
#: :mod:`mpsflow.backend_cpu`, CUDA's kernel ``k_<name>`` of :mod:`mpsflow.backend_cuda`, with the
#: same arguments.
LOOPS = ("viscosity_gravity", "number_density_and_surface", "ppe_system", "gradient_correction", "relax_memory", "move",
         "shift")


class StageSequence:
    """The shared stages; a backend subclasses it and gives the four primitives below."""

    # ------------------------------------------------------------ a backend's primitives
    def launch(self, name: str, s, *args):
        """Run the per-particle loop ``name`` over the state's particles."""
        raise NotImplementedError

    def neighbour_list(self, s) -> tuple:
        """(nbr, nbr_base, nbr_count, stride): the list's entries (:mod:`mpsflow.neighbours`)."""
        raise NotImplementedError

    def move_walls(self, s, walls, pos_out, vel_out):
        """Moving walls to the step's end (``walls``: the bodies' (shift, velocity))."""
        raise NotImplementedError

    def fluid_stats(self, s, pos_a, pos_b, vel) -> tuple[float, float, int]:
        """(largest fluid speed, largest |pos_a - pos_b| of a fluid particle, free-surface count)."""
        raise NotImplementedError

    # ------------------------------------------------------------ the stages
    def viscosity_and_gravity(self, s):
        """V* = V^n + dt (nu <lap V> + g), docs/method.md eq. (11)."""
        pm = s.params
        gx, gy, gz = pm.gravity
        self.launch("viscosity_gravity", s, s.pos, s.vel, s.ptype, *self.neighbour_list(s), pm.re_lap, pm.lap_coef,
                    pm.nu, pm.dt, gx, gy, gz, s.vel_star)

    def number_density_and_free_surface(self, s, at_star=True):
        """n* and the surface test, docs/method.md eqs. (4), (8)-(10), and each particle's PPE role."""
        pm = s.params
        self.launch("number_density_and_surface", s, s.pos_star if at_star else s.pos, s.ptype,
                    *self.neighbour_list(s), pm.re_n, pm.consts.n0, pm.d_over_n0, pm.low, pm.high, pm.alpha_f0,
                    pm.solve_surface, s.ndens, s.surface, s.bc)

    def assemble_pressure_equation(self, s):
        """Every row of the PPE (:func:`mpsflow.operators.ppe_equation`)."""
        pm = s.params
        self.launch("ppe_system", s, s.pos_star, s.vel_star, s.ptype, s.bc, s.surface, s.ndens, s.normal,
                    s.pmem if pm.bulk_relaxation > 0.0 else s.pressure, *self.neighbour_list(s), pm.ppe_row(), s.b,
                    s.row_len, s.col, s.val, s.diag)

    def correct_predicted_velocity(self, s):
        """V* - dt/rho <grad P> (eq. 14, at r*) in place of V* for the next PPE assembly; V* kept
        aside until :meth:`restore_predicted_velocity` (docs/method.md eq. 53)."""
        self.launch("gradient_correction", s, s.pos_star, s.vel_star, s.pressure, s.ptype, s.pmem,
                    *self.neighbour_list(s), s.params.correction(), s.vel_tmp)
        s.vel_star, s.vel_tmp = s.vel_tmp, s.vel_star

    def restore_predicted_velocity(self, s):
        s.vel_star, s.vel_tmp = s.vel_tmp, s.vel_star

    def relax_pressure_memory(self, s):
        """docs/method.md eq. (52): the bulk viscosity's remembered pressure follows the solved one."""
        self.launch("relax_memory", s, s.pressure, s.pmem, s.params.bulk_relaxation)

    def correct_velocity_and_position(self, s, walls=None):
        """V^{n+1} (eq. 14 with the stabilisers, eqs. 40, 41) and r^{n+1} = r^n + dt V^{n+1}
        (eq. 15), the moving walls where predict_positions put them; returns (the largest fluid
        speed, the free-surface count)."""
        pm = s.params
        self.launch("gradient_correction", s, s.pos_star, s.vel_star, s.pressure, s.ptype, s.pmem,
                    *self.neighbour_list(s), pm.correction(), s.vel)
        self.launch("move", s, s.pos, s.vel, s.ptype, pm.dt, s.pos_star)
        if walls is not None:
            self.move_walls(s, walls, s.pos_star, s.vel)
        s.pos, s.pos_star = s.pos_star, s.pos
        vmax, _, surf = self.fluid_stats(s, s.pos, s.pos, s.vel)
        return vmax, surf

    def shift_particles(self, s):
        """docs/method.md eqs. (37), (38) at r^{n+1}: the fluid particles shifted."""
        pm = s.params
        self.launch("shift", s, s.pos, s.vel, s.ptype, s.surface, *self.neighbour_list(s), pm.re_n, pm.consts.n0,
                    pm.shifting_coef, pm.shifting_cap, s.pos_star)
        s.pos, s.pos_star = s.pos_star, s.pos

    def drift_since_build(self, s) -> float:
        """Largest fluid displacement since the neighbour list was built."""
        return self.fluid_stats(s, s.pos, s.pos_build, s.vel)[1]
