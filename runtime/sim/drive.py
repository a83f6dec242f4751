"""The robot's encoders and drives between the plant and the controller, as a real robot closes the
loop: what the controller reads ([sensor] encoder_resolution, velocity, velocity_cutoff) and what
the plant gets ([loop] delay, [actuator] tau_rate_max, tau_noise, seed).

Per period k (the same arithmetic as pfc_drive.c, so the Python loop and the C engine agree bit
for bit):
  q_m = floor(q / res + 1/2) res                       the encoder's count (res per joint; none: q)
  v   = dq                                             velocity = "exact"
        (q_m,k - q_m,k-1) / Ts                         velocity = "difference"
        v_k-1 + alpha ((q_m,k - q_m,k-1) / Ts - v_k-1) velocity = "filtered", alpha = 1 - exp(-2 pi f_c Ts)
  tau_applied,k = clip(tau_cmd,k-d, tau_applied,k-1 -+ tau_rate_max Ts) + r sin(2 pi q_k / P) + n_k
with the initial velocity dq0 as the estimate at k = 0, the first command before it (k < d), the
torque ripple r = [actuator] tau_ripple of period P = ripple_period in the plant's q at sample k
(a drive's cogging), and n_k ~ N(0, tau_noise) per joint, drawn once from [actuator] seed.
Without any of these keys the drive is inactive and the loop is the exact one (the controller reads the plant's q, dq, the plant
gets the step's tau).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError

VELOCITY = ("exact", "difference", "filtered")  # [sensor] velocity
DELAY_MAX = 3  # periods (PFC_DRIVE_DELAY_MAX of pfc_drive.h)
TWO_PI = 2.0 * math.pi  # pfc_drive.c's TWO_PI
KEYS = {"sensor": ("encoder_resolution", "velocity", "velocity_cutoff"), "loop": ("delay",),
        "actuator": ("tau_rate_max", "tau_noise", "seed", "tau_ripple", "ripple_period")}
# (KEYS: the keys that make the drive active)


def per_joint(value, m: int, what: str) -> np.ndarray:
    """A number or a list of m numbers as m floats; a one-line error naming `what` otherwise."""
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.size == 1:
        return np.full(m, float(a[0]))
    if a.size != m:
        raise ConfigError(f"{what} has {a.size} entries; the robot has {m} joints (give one number or {m})")
    return a.copy()


class Drive:
    """Encoders, velocity estimate, delay, rate limit and torque noise of one run (`cfg`: the merged
    config; m joints, period Ts, `steps` periods). `active` is False without any of its keys."""

    def __init__(self, cfg: dict, m: int, Ts: float, steps: int):
        sensor, loop, act = cfg.get("sensor", {}), cfg.get("loop", {}), cfg.get("actuator", {})
        self.active = any(k in cfg.get(s, {}) for s, keys in KEYS.items() for k in keys)
        self.m, self.Ts, self.steps = m, float(Ts), steps
        res = sensor.get("encoder_resolution")
        self.resolution = None if res is None else per_joint(res, m, "[sensor] encoder_resolution")
        self.velocity = sensor.get("velocity", "exact")
        cutoff = sensor.get("velocity_cutoff")
        if self.velocity == "filtered" and cutoff is None:
            raise ConfigError('[sensor] velocity = "filtered" needs velocity_cutoff (Hz)')
        if cutoff is not None and self.velocity != "filtered":
            raise ConfigError('[sensor] velocity_cutoff is the filter\'s: set velocity = "filtered"')
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * float(cutoff) * self.Ts) if cutoff is not None else 0.0
        self.delay = loop.get("delay", 0)
        rate = act.get("tau_rate_max")
        self.dtau_max = None if rate is None else per_joint(rate, m, "[actuator] tau_rate_max") * self.Ts
        ripple, period = act.get("tau_ripple"), act.get("ripple_period")
        if (ripple is None) != (period is None):
            raise ConfigError("[actuator] tau_ripple and ripple_period go together: give both (amplitude and its "
                              "period in the joint's position) or neither")
        self.ripple = None if ripple is None else per_joint(ripple, m, "[actuator] tau_ripple")
        self.ripple_period = None if period is None else per_joint(period, m, "[actuator] ripple_period")
        std = act.get("tau_noise")
        self.tau_noise = None
        if std is not None and np.any(per_joint(std, m, "[actuator] tau_noise") > 0):
            rng = np.random.default_rng(int(act.get("seed", 0)))
            self.tau_noise = rng.normal(0.0, 1.0, (steps, m)) * per_joint(std, m, "[actuator] tau_noise")
        self.log: dict = {}

    def reset(self, q0, dq0, n: int | None = None) -> None:
        """Before period 0; the log's q_meas, dq_meas, tau_applied get n rows (default: steps)."""
        m, n = self.m, self.steps if n is None else n
        self.dq0 = np.array(dq0, dtype=float)
        self.q_prev, self.v, self.tau_last = np.zeros(m), np.zeros(m), np.zeros(m)
        self.ring = np.zeros((DELAY_MAX + 1, m))
        self.log = {"q_meas": np.zeros((n, m)), "dq_meas": np.zeros((n, m)), "tau_applied": np.zeros((n, m))}

    def measure(self, q, dq, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The controller's q and dq of sample k from the plant's (new arrays)."""
        qm = np.array(q, dtype=float)
        if self.resolution is not None:
            on = self.resolution > 0
            qm[on] = np.floor(qm[on] / self.resolution[on] + 0.5) * self.resolution[on]
        if k == 0:
            self.v = self.dq0.copy()
        elif self.velocity != "exact":
            diff = (qm - self.q_prev) / self.Ts
            self.v = self.v + self.alpha * (diff - self.v) if self.velocity == "filtered" else diff
        self.q_prev, self.q_plant = qm, np.array(q, dtype=float)
        dqm = np.array(dq, dtype=float) if self.velocity == "exact" else self.v.copy()
        self.log["q_meas"][k], self.log["dq_meas"][k] = qm, dqm
        return qm, dqm

    def actuate(self, tau, k: int) -> np.ndarray:
        """The torque the plant gets in period k from the step's command of sample k."""
        ring = len(self.ring)
        if k == 0:
            self.ring[:] = tau
        self.ring[k % ring] = tau
        out = self.ring[(k - self.delay + ring) % ring].copy()
        if self.dtau_max is not None and k > 0:
            on = self.dtau_max > 0
            lo, hi = self.tau_last - self.dtau_max, self.tau_last + self.dtau_max
            out = np.where(on & (out < lo), lo, out)
            out = np.where(on & (out > hi), hi, out)
        self.tau_last = out
        if self.ripple is not None:  # math.sin per joint: the C library's sin, as pfc_drive.c calls it
            out = np.array([t + r * math.sin(TWO_PI * q / p) if r != 0.0 else t
                            for t, r, q, p in zip(out, self.ripple, self.q_plant, self.ripple_period)])
        applied = out + self.tau_noise[k] if self.tau_noise is not None else out
        self.log["tau_applied"][k] = applied
        return applied

    def cut(self, rows: int) -> None:
        for key in self.log:
            self.log[key] = self.log[key][:rows]
