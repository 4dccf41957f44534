"""Physics settings of the twin: solver, contact and material parameters (SI units).

Choices, measured with ``benchmarks/bench_twin.py`` and side-by-side variant runs (140
particles, one push through a blob, 4-6 seeds, CPU time) on the 2-core project machine:

- ``maximal_coordinates=True`` for the particles (NOTES.md: ~1.85x) and
  ``solver_iterations=10`` instead of 50 (~2.3x): together ~3x, particles delivered per seed
  within 1-3 of the defaults' (chaotic granular flow differs by that much anyway).
- ``deterministicOverlappingPairs`` left at PyBullet's default (off): sorting the pairs cost
  ~15 % of a step, and the fixed build order already makes runs bit-reproducible (tested).
- time step 1/180 s instead of PyBullet's 1/240 s: ~1.3x (4-6 seeds, three runs: 3.9-4.8x
  the defaults, against 3.0-3.7x at 1/240 s in the same runs); particles delivered by the
  push 33.5 against 35.5 at 1/240 s and 39.5 with the defaults (4 seeds; per seed within
  the scatter of the chaotic flow), the largest particle overlap while ploughing 3.3-3.7 mm
  against 1.4-2.9 mm (13 mm candies), a flicked candy stops after the same 2.9-3.0 cm, and
  closed-loop episodes delivered the same (seeds 0 and 5: 88/89 and 130/130). 1/160 s
  (4.5x) let candies overlap by up to 5.8 mm, 1/120 s changed the deliveries (33 instead
  of 23 particles per push). Rejected on the way (same scene, same run): 7-8 solver
  iterations (1.1x, more overlap), split impulse off (1.03x), ERP 0.2 (1.08x), cone
  friction off (1.35x, but it delivered 58 instead of 35 particles per push), and candies
  modelled as non-rolling sliders (rolling friction off, 1000x tilt inertia: 4.1-4.5x, a
  flick slid exactly the Coulomb distance, but the closed loop pushed a third of the
  candies off the table at seed 0 - the strategies' margins were set with the
  rolling-resistance material). Sleeping is enabled (resting particles far from the tool
  cost nothing); it did not change any outcome. A solver residual threshold of 1e-5 or
  1e-4 (1.04x, 1.00x: within the noise) and rolling/spinning friction moved from the
  particles onto the table so candy-candy contacts drop their rolling rows (1.05x, and
  fewer deliveries) were not worth it.
- contact-breaking threshold 5 mm instead of PyBullet's 20 mm: ~1.4x (5 seeds, same run:
  1.42x; 2 mm gave 1.49x). Bullet widens every AABB by this threshold, so at 20 mm each
  13 mm candy's box overlaps two rings of neighbours and the broadphase creates, sorts and
  narrow-phase tests all those pairs every step. 5 mm still exceeds what a candy travels in
  one step below 0.9 m/s (the tool moves 0.28 mm per step). Particles delivered per push
  [25, 47, 27, 41, 48] against [23, 45, 28, 38, 46] at 20 mm (seeds 0-4), largest overlap
  3.3 against 3.7 mm, a flicked candy stops after 3.05 against 2.96 cm, and the resting
  pile is the same (centres 6.49 mm above the table, closest pair 13.47 mm apart).
- dormant particles (``twin.dormancy``): Bullet sleeps only whole islands, and a pile of
  touching candies is one island, so a tool at one end of a 1000-candy pile kept all 1000
  awake and every candy dropping into the box woke the heap there. Resting candies farther
  than 3 cm from anything moving are frozen (mass 0) and woken when motion or a contact
  force (> 0.05 N) reaches them; candies resting in the box stay frozen. Measured on a
  loaded machine (load ~8 on 2 cores), CPU time: one push through a blob
  (``bench_twin.py``, same run) RTF 6.39 / 2.33 / 0.64 at 140 / 500 / 1000 candies against
  5.68 / 1.02 / 0.34 without (ratios 0.99 / 2.28 / 1.88: a push through 140 candies moves
  almost all of them); closed-loop herd episodes at 140 (``bench_episode.py``, seeds 0, 1):
  physics 15.9 -> 8.7 s CPU, the episode 19.8 -> 11.6 s; development seeds 0..9 (herd,
  74..140 candies, ``eval --param physics.dormancy=false`` before): every candy in the box
  8/10 -> 7/10 (the misses end ``done`` with one candy left on the table, as before),
  cohesiveness 0.705 -> 0.709, median actions 29 -> 24.5, sim time 83.6 -> 70.6 s. The
  same recorded actions replayed open loop with and without (a closed-loop herd episode's
  first actions, recorded without): 500 candies, 25 actions: RTF 1.24 -> 2.44, in the box 268
  / 275, off the table 20 / 16; 1000 candies, 8 actions: RTF 0.44 -> 0.83, off the table
  58 / 59 (herd pushes candies off the table's sides at these sizes with or without).
- frozen particles out of the static pairs (``dormant_pairs_filtered``, ``twin.dormancy``):
  Bullet kept testing, and reporting contacts of, the pairs of two static bodies (a frozen
  candy and the table, two frozen candies): a frozen 1000-candy pile cost 1.7-2.4 ms a step
  with 1028 contacts, all read by every dormancy update; in the table's collision group
  (which the masks exclude) and asleep, 0.03-0.06 ms and 28 contacts. Measured on a loaded
  machine (load 7-10 on 2 cores), CPU time, same runs: one push through a 1000-candy blob
  (``bench_twin.py --counts 1000``, seeds 0, 1) RTF 0.79 against 0.65 with the pairs kept
  (1.22x), in the box 144 / 136, largest overlap 6.67 / 6.62 mm; on a quieter machine (load
  2-4) 1.11 against 0.82 (seed 0) and, in another run, 0.85 against 0.92 (seeds 0, 1): a
  push through the blob keeps most candies near the plough awake, so at 1000 the gain of a
  push is within the machine's drift (500 candies, seeds 0, 1: 2.43 against 1.83, 1.33x);
  waking and freezing cost 17-19 us a candy instead of 7-8 us (the body is re-added to the
  broadphase); at 140 candies the push
  moves almost all of them (per seed 0.77-1.07x, deliveries within the chaotic scatter);
  closed-loop arms herd episodes at 140 (``bench_episode.py --compare pairs``, development
  seeds 3, 4): physics 12.7 -> 7.3 s CPU, dormancy updates 7.5 -> 3.3 s, the episode 1.11x
  and 1.68x faster (median 1.39x); the granular flow differs a little, so the loop took
  other paths: seed 3 140/140 both, seed 4 137/140 -> 140/140 (both at the action budget).
- dormant clearance 2 cm instead of 3 cm (``dormant_clearance_m=0.02``, an option; the
  default stays 3 cm: at 140 candies it changed the episodes' paths, not their cost, and it
  lowers the wake guarantee, so it pays only for piles of 500-1000): the near test wakes
  every candy within the clearance plus up to 1.4 cm of grid slack of anything moving, and
  half the awake candies of a push through 1000 were awake only for that (300 of 600).
  In one check interval (6 / 180 s) a candy at 0.6 m/s travels 2 cm; the fastest candy on
  the table moved 0.06-0.09 m/s between two checks in pushes through 140 (seeds 0-2).
  Measured on a loaded machine (load 3-8 on 2 cores), CPU time, same run: one push through
  1000 candies (``bench_twin.py --counts 1000 --repeats 9 --against main``, seeds 0-2) RTF
  0.90 against 0.75 with 3 cm (1.29x) and 0.83 for main's code and settings (1.30x; the
  rest is ``twin.dormancy``'s cheaper update), in the box 125 / 121 / 121; on a quiet
  machine (load 0.5-1, same command with ``--no-previous``) 0.98 against main's 0.78
  (1.17x); in another run (seeds 0, 1) 1.13 against 0.97 with 3 cm; development seeds
  0..9, arms, herd (``eval --param
  physics.dormant_clearance_m=0.03`` being main's): 10/10 every candy in the box as before,
  cohesiveness 0.710 against 0.703 (per seed -0.034..+0.091, median -0.001), median actions
  32 against 33, median sim time 203 against 185 s (mean 211 both), none lost.
  Rejected: checking every 12 steps as well (``dormancy_check_steps=12``) looked 1.56x in
  one loaded run (seeds 0, 1) but was 0.99x on the quiet machine (seeds 0-2, RTF 1.19 both:
  the drift), and lowered cohesiveness on 8 of those 10 seeds (0.691, mean -0.011; with a
  3 mm contact-breaking threshold too 0.695, 9 of 10 lower); the 3 mm contact-breaking
  threshold alone: 1.11x at 1000 (seeds 0, 1, loaded), 0.98x at 140 (arms, seeds 0-2).
- the exact near test above 300 candies (``dormant_exact_min_particles``, ``twin.dormancy``):
  the 5 mm grid test also wakes candies up to 1.4 cm beyond the 3 cm clearance; from 300
  candies up, the resting candies it flags stay near only within the exact clearance of a
  moving centre or a low tool/link box (the wake guarantee stays 0.9 m/s). Measured, CPU
  time, same runs: one push through 1000 candies (``bench_twin.py --counts 1000 --repeats 9
  --baseline-max 0 --against main``, seeds 0-2, load 5-9 on 2 cores) RTF 0.92 against 0.83
  with the grid alone (1.20x) and main's 0.81 (1.12x), in the box 127 / 121 / 121; in an
  earlier run (seeds 0-2, load ~6) 1.01 against main's 0.69 (1.46x); in a third (load ~8,
  ``--previous clearance``) 0.81, and 1.01 with the 2 cm clearance option (1.30x, in the box
  127 / 131): RTF 1 at 1000 on this loaded machine only with the option. Not below 300: at 140
  candies the closed loop took more actions with it (development seeds 0..4, arms, herd,
  same run: 5/5 every candy in the box both, actions 39/28/28/38/65 against 27/27/24/36/61,
  cohesiveness 0.695 against 0.698, wall time not lower), a push through 140 moving almost
  every candy anyway.
- settling: the settle check reads the particles' displacement between two checks instead
  of their velocity (``settle_on_displacement``): candies pressed by a tool left down jitter
  at 1-3 cm/s without going anywhere, and kept every settle at 1000 candies at its 1.5 s cap.
- table, gate and box stay fixed-base multibodies: loading them in maximal coordinates was
  ~1.24x faster but delivered ~10 more particles per push (another contact path), rejected.
- spheres, not cylinders: discs cost about 2x per step with a tool in contact (NOTES.md
  1.8-2.7x; ``bench_twin.py --shapes`` measured 6x here), and rolling/spinning friction make the
  spheres stop like discs instead of rolling away.

``pybullet_defaults()`` is the baseline the benchmark compares against (PyBullet 3.2.7
defaults: 240 Hz, 50 solver iterations, reduced coordinates, no sleeping, 20 mm
contact-breaking threshold), on the same scene.

Material values (candies: sugar-coated, about 1.5 g, on a laminated table): lateral friction
0.4 (sugar shell on laminate slides, but a pushed pile does not flow like a liquid; Bullet
multiplies the two bodies' coefficients, so candy on table is 0.16), rolling friction 2e-3 m
and spinning friction 2e-4 m with angular damping 0.3 so a flicked sphere stops after about
3 cm like a lentil-shaped candy instead of rolling away like a marble, restitution 0.05
(candies barely bounce), linear damping 0.04 (air drag is negligible; this only bleeds off
solver jitter). The T-tool's constraint is limited
to 200 N: it ploughs through any pile without lag above ~1.5 mm, yet cannot explode the
simulation if a path grazes a wall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from twin.errors import InvalidConfig


@dataclass(frozen=True)
class PhysicsSettings:
    """Solver and material settings of one cell.

    Attributes:
        time_step_s: physics time step, seconds.
        solver_iterations: constraint-solver iterations per step (PyBullet default 50).
        maximal_coordinates: create particles and tools with ``useMaximalCoordinates``.
        enable_sleeping: let resting particles sleep (PyBullet's activation states).
        sleep_threshold_mps: a particle slower than this may fall asleep (Bullet's rule:
            below the threshold for 2 s).
        solver_residual_threshold: the solver stops iterating below this residual
            (PyBullet default 1e-7).
        contact_breaking_threshold_m: contact points are kept (and solved) for shapes this
            close; None keeps PyBullet's default.
        deterministic_pairs: sort the overlapping pairs every step (PyBullet's
            ``deterministicOverlappingPairs``); None keeps PyBullet's default. The build order
            is fixed, so runs are reproducible without it (tested).
        particle_shape: ``"sphere"`` or ``"cylinder"`` (a short disc, costs ~2x).
        particle_density_kgpm3: particle density (sugar candy ~1300 kg/m^3).
        particle_friction: lateral (Coulomb) friction coefficient of the particles.
        particle_rolling_friction_m: rolling friction of the particles. With the angular
            damping below, a candy flicked at 0.3 m/s over the table comes to rest after about
            3 cm (measured), as lentil-shaped candies slide and stop; with 2e-4 and 0.04 a
            sphere rolled 23 cm like a marble, and candies squeezed out between the crossbar
            and a wall rolled along it and off the table.
        particle_spinning_friction_m: spinning friction of the particles.
        particle_restitution: coefficient of restitution of the particles.
        particle_linear_damping: linear velocity damping, 1/s-like PyBullet factor.
        particle_angular_damping: angular velocity damping.
        table_friction: lateral friction of table, walls, box.
        tool_friction: lateral friction of the T-tool.
        tool_max_force_n: force limit of the constraint that drives a tool (kinematic mode).
        tool_speed_mps: tooltip speed along a herd/push path.
        lower_speed_mps: vertical speed when lowering or lifting the tool.
        settle_speed_mps: particles count as settled when all move slower than this.
        settle_max_s: upper bound on the settling time after an action.
        settle_check_s: interval between settle checks.
        settle_on_displacement: a particle's settle speed is its displacement between two
            checks over the time between (else its velocity, which counts solver jitter).
        dormancy: freeze resting particles far from anything moving (``twin.dormancy``).
        dormant_speed_mps: a particle slower than this counts as resting (dormancy).
        dormant_clearance_m: a resting particle is frozen only this far (horizontally) from
            every moving particle, tool or arm link; a frozen one is woken when closer.
        dormancy_check_steps: physics steps between two dormancy updates.
        dormant_wake_force_n: a particle in a contact pressed harder than this counts as
            moving (dormancy); about 3.4 candy weights.
        dormant_pairs_filtered: a frozen particle is also left out of the pair search
            against the other static bodies (table, walls, frozen particles) and put to
            sleep (``twin.dormancy``); False keeps those pairs, as before.
    """

    time_step_s: float = 1.0 / 180.0
    solver_iterations: int = 10
    maximal_coordinates: bool = True
    enable_sleeping: bool = True
    sleep_threshold_mps: float = 0.04
    solver_residual_threshold: float = 1e-7
    contact_breaking_threshold_m: float | None = 0.005
    deterministic_pairs: bool | None = None
    particle_shape: str = "sphere"
    particle_density_kgpm3: float = 1300.0
    particle_friction: float = 0.4
    particle_rolling_friction_m: float = 2e-3
    particle_spinning_friction_m: float = 2e-4
    particle_restitution: float = 0.05
    particle_linear_damping: float = 0.04
    particle_angular_damping: float = 0.3
    table_friction: float = 0.4
    tool_friction: float = 0.3
    tool_max_force_n: float = 200.0
    tool_speed_mps: float = 0.05
    lower_speed_mps: float = 0.10
    settle_speed_mps: float = 0.005
    settle_max_s: float = 1.5
    settle_check_s: float = 0.05
    settle_on_displacement: bool = True
    dormancy: bool = True
    dormant_speed_mps: float = 0.01
    dormant_clearance_m: float = 0.03
    dormancy_check_steps: int = 6
    dormant_wake_force_n: float = 0.05
    dormant_pairs_filtered: bool = True
    dormant_exact_min_particles: int = 300

    def __post_init__(self) -> None:
        positive = (
            "time_step_s",
            "particle_density_kgpm3",
            "tool_max_force_n",
            "tool_speed_mps",
            "lower_speed_mps",
            "settle_speed_mps",
            "settle_check_s",
            "dormant_speed_mps",
            "dormant_clearance_m",
            "dormant_wake_force_n",
        )
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InvalidConfig(f"{name} must be a positive finite number, got {v!r}")
        nonneg = (
            "particle_friction",
            "particle_rolling_friction_m",
            "particle_spinning_friction_m",
            "particle_restitution",
            "particle_linear_damping",
            "particle_angular_damping",
            "table_friction",
            "tool_friction",
            "settle_max_s",
        )
        for name in nonneg:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise InvalidConfig(f"{name} must be a finite number >= 0, got {v!r}")
        if not 1e-4 <= self.time_step_s <= 0.02:
            raise InvalidConfig(f"time_step_s must be in [1e-4, 0.02] s, got {self.time_step_s}")
        if not (isinstance(self.solver_iterations, int) and 1 <= self.solver_iterations <= 500):
            raise InvalidConfig(
                f"solver_iterations must be an int in 1..500, got {self.solver_iterations!r}"
            )
        if not (
            isinstance(self.dormancy_check_steps, int) and 1 <= self.dormancy_check_steps <= 100
        ):
            raise InvalidConfig(
                f"dormancy_check_steps must be an int in 1..100, got {self.dormancy_check_steps!r}"
            )
        if not (
            isinstance(self.dormant_exact_min_particles, int)
            and not isinstance(self.dormant_exact_min_particles, bool)
            and self.dormant_exact_min_particles >= 0
        ):
            raise InvalidConfig(
                "dormant_exact_min_particles must be an int >= 0, got "
                f"{self.dormant_exact_min_particles!r}"
            )
        if self.particle_shape not in ("sphere", "cylinder"):
            raise InvalidConfig(
                f"particle_shape must be 'sphere' or 'cylinder', got {self.particle_shape!r}"
            )
        if self.particle_restitution > 1:
            raise InvalidConfig(
                f"particle_restitution must be in [0, 1], got {self.particle_restitution}"
            )
        if self.tool_speed_mps > 1.0:
            raise InvalidConfig(f"tool_speed_mps must be <= 1.0 m/s, got {self.tool_speed_mps}")

    @classmethod
    def pybullet_defaults(cls) -> PhysicsSettings:
        """The same scene with PyBullet's default solver settings (the benchmark baseline)."""
        return cls(
            time_step_s=1.0 / 240.0,
            solver_iterations=50,
            maximal_coordinates=False,
            enable_sleeping=False,
            contact_breaking_threshold_m=None,
            dormancy=False,
            settle_on_displacement=False,
        )

    def with_changes(self, **changes: object) -> PhysicsSettings:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]
