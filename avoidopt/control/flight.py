"""Flight: the threat test along the reference, and the true aircraft flown by pilot or plan."""

from __future__ import annotations

import numpy as np

from avoidopt.aircraft.simulate import flight_path, fly
from avoidopt.control.plan import EPS_S, Flown, Plan, samples
from avoidopt.control.tracking import FeedbackTracker
from avoidopt.ocp import OCPData
from avoidopt.scenario.simulation import Simulation
from avoidopt.verify.clearance import Clearance, Segments


class Flight:
    """The aircraft of one episode: what it would meet, and what it flew (:attr:`flown`).

    Args:
        data: The scene's resolved numbers (aircraft, PVs, bounds, rate limits).
        settings: Episode settings (sampling, cycle, tracking).
        clearance: The scene's regions, indexed, for the threat test.
    """

    def __init__(self, data: OCPData, settings: Simulation, clearance: Clearance):
        self.data = data
        self.clearance = clearance
        self.settings = settings
        self.ac = data.aircraft
        self.tf_s = data.N * data.dt_s
        self.track = settings.tracking
        self.tracker = (FeedbackTracker(self.track, data)
                        if self.track.mode == "feedback" else None)
        self.flown = Flown()

    def time_to_entry(self, x: np.ndarray, u: np.ndarray,
                      t0_s: float) -> tuple[float, str] | None:
        """Time (s) until the reference comes within the clearance asked of a PV; its name.

        The reference flies from ``x`` with the input ``u`` held. It is sampled every
        ``min(sample_s, 0.1)`` s and judged on its chords (:mod:`avoidopt.verify.clearance`),
        not its samples: a wall thinner than a sample's travel is seen. None when it
        keeps the clearance for one horizon.
        """
        t_rel = samples(0.0, self.tf_s, min(self.settings.sample_s, 0.1))
        _, path = fly(self.ac, x, u, self.tf_s, t_rel)
        return self._first_within(path[:, :3], t0_s + t_rel, t0_s)

    def _first_within(self, p: np.ndarray, t: np.ndarray, t0_s: float
                      ) -> tuple[float, str] | None:
        """The first chord of the path ``p`` (times ``t``) within the clearance of a PV."""
        margin = self.data.margin_m
        near = self.clearance.nearest(Segments.path(p, t), margin)
        within = np.flatnonzero(near.distance_m < margin)
        if within.size == 0:
            return None
        k = int(within[0])
        return float(t[k] - t0_s), self.clearance.names[int(near.region[k])]

    def limit(self, u: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """The pilot's command within the input bounds and the rate limits over a cycle."""
        step = self.data.u_rate * self.settings.cycle_s
        u = np.clip(u, u_prev - step, u_prev + step)
        return np.clip(u, self.data.u_lb, self.data.u_ub)

    def _truth(self, x: np.ndarray, u, duration_s: float, t_eval: np.ndarray):
        """The true aircraft (with the tracking settings' wind and thrust mismatch)."""
        return fly(self.ac, x, u, duration_s, t_eval, self.track.wind_mps,
                   self.track.thrust_factor)[1]

    def fly_pilot(self, x: np.ndarray, u: np.ndarray, t0: float, t1: float) -> np.ndarray:
        """Fly the pilot's input ``u`` over [t0, t1] from the true state ``x``; the state at t1."""
        t = samples(t0, t1, self.settings.sample_s)
        xs = self._truth(x, u, t1 - t0, t - t0)
        self.flown.add(t, xs, u, "pilot")
        return xs[-1]

    def fly_plan(self, plan: Plan, t0: float, t1: float, x: np.ndarray) -> np.ndarray:
        """Fly ``plan`` over [t0, t1] from the true state ``x``; returns the state at t1.

        Perfect tracking: from each node the model's dynamics under its input (``x`` is
        then on the plan). Feedback: the true aircraft under the tracker, against the
        plan's continuous path.
        """
        dt = float(plan.sol.t_s[1] - plan.sol.t_s[0])
        t = t0
        while t < t1 - EPS_S:
            k = plan.node_before(t)
            tk = plan.start_s + k * dt
            seg_end = min(t1, tk + dt)
            ts = samples(t, seg_end, self.settings.sample_s)
            u_k = plan.sol.u[k]
            if self.tracker is None:
                xs = fly(self.ac, plan.nodes[k], u_k, seg_end - tk, ts - tk)[1]
                self.flown.add(ts, xs, u_k, "override", np.zeros(len(ts)))
            else:
                ref = flight_path(self.ac, plan.nodes[k], u_k, dt)
                off = t - tk
                self.tracker.accumulate(ref(off), x, seg_end - t)

                def law(tau, xx, ref=ref, off=off, u_k=u_k):
                    return self.tracker.input(ref(off + tau), u_k, xx, self.track.wind_mps)

                xs = self._truth(x, law, seg_end - t, ts - t)
                xr = ref(ts - tk).T
                us = [law(tau, xx) for tau, xx in zip(ts - t, xs, strict=True)]
                self.flown.add(ts, xs, us, "override",
                               np.linalg.norm(xs[:, :3] - xr[:, :3], axis=1))
            x = xs[-1]
            t = seg_end
        return x

    def state_on(self, plan: Plan, t_s: float) -> np.ndarray:
        """The state at ``t_s`` of an aircraft flying ``plan``."""
        if t_s >= plan.end_s - EPS_S:
            return plan.nodes[-1].copy()
        k = plan.node_before(t_s)
        tk = plan.start_s + k * float(plan.sol.t_s[1] - plan.sol.t_s[0])
        return fly(self.ac, plan.nodes[k], plan.sol.u[k], t_s - tk)[1][-1]
