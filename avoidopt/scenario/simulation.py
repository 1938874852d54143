"""A scenario's ``simulation`` section: pilots, trigger, tracking, deadlines, the loop."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from avoidopt.scenario.fields import (
    Frozen,
    Vec3,
)


class ConstantPilotSpec(Frozen):
    """A pilot who holds the scenario's initial input for the whole episode."""

    kind: Literal["constant"] = "constant"


class ScheduleEntry(Frozen):
    """From ``t_s`` on, the pilot commands these inputs (omitted ones keep their value)."""

    t_s: float = Field(ge=0.0)
    """Time (s) from the start of the episode."""
    mu_deg: float | None = Field(None, ge=-89.0, le=89.0)
    """Bank angle (deg)."""
    alpha_deg: float | None = None
    """Angle of attack (deg)."""
    throttle: float | None = Field(None, ge=0.0, le=1.0)
    """Throttle in [0, 1]."""


class SchedulePilotSpec(Frozen):
    """A pilot who follows a time schedule of inputs, piecewise constant."""

    kind: Literal["schedule"]
    inputs: list[ScheduleEntry] = Field(min_length=1)
    """Entries in increasing ``t_s``."""

    @field_validator("inputs")
    @classmethod
    def _sorted(cls, v: list[ScheduleEntry]) -> list[ScheduleEntry]:
        times = [e.t_s for e in v]
        if times != sorted(times):
            raise ValueError("schedule entries must be in increasing t_s")
        return v


class PursuitPilotSpec(Frozen):
    """A hostile pilot who steers at a PV (pursuit guidance).

    Bank from the heading error, pitch from the flight-path error towards an aim point,
    within the bounds.
    """

    kind: Literal["pursuit"]
    target: str
    """Name of the PV aimed at."""
    aim_offset_m: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Aim point relative to the target's centre (m)."""
    bank_per_heading_error: float = Field(2.0, gt=0.0)
    """Commanded bank angle per unit heading error (rad/rad)."""
    alpha_per_path_error: float = Field(0.5, gt=0.0)
    """Angle-of-attack increment over trim per unit flight-path error (rad/rad)."""


PilotSpec = Annotated[ConstantPilotSpec | SchedulePilotSpec | PursuitPilotSpec,
                      Field(discriminator="kind")]


class Trigger(Frozen):
    """When the override takes control from the pilot."""

    mode: Literal["last_chance", "time_to_entry"] = "last_chance"
    """``last_chance``: when the probe from the state one cycle further ahead finds no plan, i.e.
    at the last cycle from which an avoidance plan is known to exist; ``time_to_entry``:
    when the reference enters a PV within ``time_to_entry_s``."""
    time_to_entry_s: float = Field(8.0, gt=0.0)
    """Threshold (s) on the time to PV entry along the reference (``time_to_entry``)."""
    probe: Literal["soft", "hard"] = "soft"
    """How ``last_chance`` asks whether a plan exists one cycle further ahead. ``soft``:
    the hard problem briefly from the plan in hand shifted, then the least-penetration
    problem from the reference and both turns, whose "no" takes tens of iterations;
    ``hard``: the cycle's own solve (``fallback``) one cycle further ahead; with
    ``fallback: hard`` it seldom proves infeasibility before the deadline and so fires on
    the deadline."""


class Tracking(Frozen):
    """How the plan is flown after the trigger, and how the true aircraft differs."""

    mode: Literal["perfect", "feedback"] = "perfect"
    """``perfect``: the plan's nodes are flown exactly (the paper's assumption);
    ``feedback``: an inner loop on the ground velocity's climb angle and course and on
    airspeed (with height, cross-track and along-track corrections) tracks the plan on
    the true aircraft."""
    wind_mps: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Constant wind (m/s) on the true aircraft, unknown to the planner."""
    thrust_factor: float = Field(1.0, gt=0.0)
    """True thrust over modelled thrust: a model mismatch unknown to the planner."""
    angle_gain: float = Field(2.0, gt=0.0)
    """Inner loop: angle of attack per climb-angle error (rad/rad)."""
    bank_gain: float = Field(5.0, gt=0.0)
    """Inner loop: bank angle per course error (rad/rad)."""
    speed_gain_per_mps: float = Field(0.1, gt=0.0)
    """Inner loop: throttle per airspeed error (1/(m/s))."""
    path_gain_per_s: float = Field(0.3, gt=0.0)
    """Outer corrections: commanded angle (rad) per position error over airspeed (1/s)."""


class Simulation(Frozen):
    """The receding-horizon episode of ``avoidopt simulate`` (paper Sections II.D, III.B)."""

    duration_s: float = Field(40.0, gt=0.0, le=3600.0)
    """Length of the simulated episode (s)."""
    cycle_s: float = Field(1.2, gt=0.0)
    """Period of the outer loop (s): one solve per cycle."""
    delay_s: float | None = Field(None, gt=0.0)
    """Trigger delay t_d (s): each solve starts from the state predicted t_d ahead, the
    time it has to finish; default the cycle. At most the cycle."""
    init: Literal["shift", "shift-duals", "reference", "zero"] = "shift"
    """Initial guess of each solve after the first: a previous solution shifted (with its
    multipliers for ``shift-duals``), the reference, or zero."""
    deadline: Literal["wall", "iterations", "none"] = "wall"
    """How a cycle's solves are held to their deadline: ``wall`` stops Ipopt at
    ``deadline_s`` of wall time (``max_wall_time``); ``iterations`` gives them
    ``deadline_iterations`` instead, for runs that reproduce on a noisy machine; ``none``
    only records lateness. A late solve's plan is never flown and a late probe is no
    last-chance signal."""
    deadline_s: float | None = Field(None, gt=0.0)
    """Time (s) a cycle's solves have, all together; default the trigger delay t_d."""
    deadline_iterations: int = Field(150, ge=1, le=100_000)
    """Ipopt iterations a cycle's solves have, all together, with ``deadline: iterations``."""
    first_guess_share: float = Field(0.25, gt=0.0, le=1.0)
    """Share of a cycle's deadline (wall time or iterations) the configured guess may use
    before the fallbacks get what is left; 1 leaves them only what it did not use. Over
    21 trap episodes the shifted starts that solved took 9-17 iterations and the zero
    starts 19-107 (most under 50, 5-7 ms each); the failing ones run to hundreds. With
    0.4 the first fallback often ran out of its share where no plan exists (its "no"
    needs 0.2-0.3 s). With 0.1 over the trap campaign (2026-12-17) the zero starts that
    solve in 0.1-0.3 s were cut: their median solve went 0.098 -> 0.200 s and
    the cycles over 0.25 s from 6.4 to 11.3 % of all."""
    fallback: Literal["soft", "hard"] = "soft"
    """What a cycle's solve tries after its configured guess fails. ``soft``: the
    least-penetration problem from the reference and both turns, which on sampled trap
    states found a plan wherever those hard starts did and otherwise converged to a
    definite "no" (with the plan of least penetration) in tens of iterations; ``hard``:
    the hard problem from each of them, which where no plan exists runs to the
    deadline."""
    second_guess: Literal["auto", "none", "process"] = "auto"
    """``process``: a second guess (``second_guess_init``) starts with the configured
    guess, in a second process (:mod:`avoidopt.control.second`), with its own share of
    the deadline; the first to find a plan stops the other. Needs ``deadline: wall`` and
    a spare core. ``none``: the fallbacks follow the configured guess in turn. ``auto``:
    ``process`` where the deadline is wall time and the machine has two cores for each
    episode flown at once on it (``avoidopt simulate`` on two cores; a campaign with
    one local worker per two cores), else ``none``. Over the 800 episodes of the
    trap-encounters campaign (2026-12-18) the solve p95 went 0.349 s (sequential, two
    workers) -> 0.100 s (one worker and its helper), cycles over 0.25 s 5.9 -> 2.1 %."""
    second_guess_init: Literal["shift", "fallback"] = "shift"
    """What the second process starts from. ``shift``: the latest feasible plan shifted
    (the ``shift`` guess) where the configured guess is another one and there is such a
    plan, with the configured guess's share of the deadline; the first fallback
    otherwise. ``fallback``: always the first fallback. On the same 320 trap episodes
    (2026-12-18, a faster day) ``shift`` gave a solve p95 of 0.114 s against 0.130 s."""
    startup: Literal["helper", "none"] = "none"
    """``helper``: while there is no plan to shift (``init: shift``), the helper process
    of ``second_guess`` solves the hard problem from the first such cycle's state and the
    scenario's ``init``, without a deadline; the cycles go on meanwhile (the backstop
    stands in), and once that plan is back it is the plan the next cycles shift. Where a
    cold solve takes many cycles (a dense district: 56 iterations, 11 s) the loop would
    otherwise never have a plan to shift. ``none``: every cycle starts from its own guess."""
    pilot: PilotSpec = Field(default_factory=ConstantPilotSpec)
    """Who flies before the override and after it ends."""
    trigger: Trigger = Field(default_factory=Trigger)
    """When the override fires."""
    replan: bool = False
    """After the trigger, switch to each newer feasible plan (receding horizon) instead of
    flying the triggering plan to its end, as the paper does. A plan of least
    penetration, flown when no plan was found, gives way to the first feasible plan
    either way."""
    backstop: bool = True
    """Fly the recovery backstop's escapes every cycle (:mod:`avoidopt.control.backstop`)
    and engage the best when a threat is known and no NLP plan is ready in time: at the
    backstop's own last chance, or when the probe was late or skipped. ``false``: the
    loop as the paper has it, where a late plan lets the pilot fly on."""
    sample_s: float = Field(0.05, gt=0.0, le=1.0)
    """Spacing (s) of the recorded flown path."""
    tracking: Tracking = Field(default_factory=Tracking)
    """Inner loop and disturbances of the true aircraft."""

    @model_validator(mode="after")
    def _delay(self) -> Simulation:
        if self.delay_s is not None and self.delay_s > self.cycle_s:
            raise ValueError("delay_s must not exceed cycle_s")
        if self.second_guess == "process" and self.deadline != "wall":
            raise ValueError("second_guess: process needs deadline: wall (which of two "
                             "processes answers first is a matter of wall time)")
        return self

    @property
    def t_d_s(self) -> float:
        """The trigger delay (s)."""
        return self.cycle_s if self.delay_s is None else self.delay_s

    @property
    def deadline_time_s(self) -> float:
        """The time (s) a cycle's solves have: ``deadline_s``, default t_d."""
        return self.t_d_s if self.deadline_s is None else self.deadline_s
