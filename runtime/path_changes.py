"""Paths that change while the robot moves, in the simulation loops: `[[path.changes]]` of the
TOML config and the restartable tangential reference.

A change is applied before the control step of the first period k with k Ts >= at:
  mode = "swap":   Controller.set_path(new path, policy) at the measured q of that period; the
                   reference restarts on the new path (TangentialReference.restart).
  mode = "extend": Controller.extend_path(points[, orientations]) behind the end of the open
                   path (passed segments dropped: a ring buffer); the reference is unchanged.

The reference: eta1^p(t) = r(t) + o with r the generated pfc_reference (its plan, p_ref) and an
offset o, so a restart moves the plan onto the new path's arc length without touching its velocity
or acceleration. At a swap the offset is chosen so that the tangential tracking error
eta1 - eta1^p of the step before the swap continues unchanged on the new path; velocity and
acceleration of the reference are those of the plan, so nothing in the tangential channel jumps.
When the plan's end plus the offset lies beyond the new path's end, the plan's end is moved
(retarget) if that changes no value of r from now on to rounding (the plan is still before its
deceleration); otherwise the swap is refused. The simulated workpiece (the plant's table) stays
the path of the config: a swap changes what the controller follows, not the part.
"""
from __future__ import annotations

import numpy as np

from .library import CFunction, Layout, PfcgenError
from .path import Path

MODES = ("swap", "extend")
END_MARGIN = 1e-4  # m: a retargeted plan ends this much before the end of an open path


class TangentialReference:
    """eta1^p(t), its first and second derivative: the generated plan pfc_reference plus an offset."""

    def __init__(self, lib, p_ref_overrides: dict):
        self.fn = CFunction("pfc_reference", lib)
        self.layout = Layout("p_ref", lib)
        p = self.layout.nominal()
        for k, v in p_ref_overrides.items():
            p[self.layout.index(k)] = v
        self.fn.input("p_ref")[:] = p
        self.offset = 0.0
        self.value = np.zeros(3)  # eta1^p, its derivatives: the latest evaluate()
        self._t, self._out = self.fn.input("t"), self.fn.output("eta1_ref")

    @property
    def p_ref(self) -> np.ndarray:
        return self.fn.input("p_ref")

    def t_end(self) -> float:
        self.fn()
        return float(self.fn.output("t_end")[0])

    def plan(self, t) -> np.ndarray:
        self._t[0] = t
        self.fn()
        return self._out.copy()

    def evaluate(self, t) -> np.ndarray:
        self._t[0] = t
        self.fn()
        self.value[:] = self._out
        self.value[0] += self.offset
        return self.value

    def end(self) -> float:
        """Where the motion ends, on the current path's arc length."""
        return float(self.p_ref[self.layout.index("end")]) + self.offset

    def retarget(self, end: float, t: float) -> None:
        """Move the plan's end to `end` (current path's arc length) without a jump at t or later:
        refused unless the new plan equals the old one at t (value, velocity, acceleration)."""
        i = self.layout.index("end")
        before = self.plan(t)
        old_end = float(self.p_ref[i])
        self.p_ref[i] = end - self.offset
        after = self.plan(t)
        if not np.allclose(before, after, rtol=0.0, atol=1e-12):
            self.p_ref[i] = old_end
            raise PfcgenError(f"the tangential reference cannot end at eta1 = {end:.4f} m without a jump at "
                              f"t = {t:.3f} s (its plan is decelerating already)")

    def restart(self, t: float, eta1_new: float, tracking_error: float) -> None:
        """Continue on a new path at t: eta1^p(t) = eta1_new - tracking_error, same velocity and
        acceleration (the plan's)."""
        self.offset = eta1_new - tracking_error - float(self.plan(t)[0])


def check_changes(changes, has_orientation: bool) -> list[dict]:
    """The [[path.changes]] list: each a table with at, points, mode (and orientations for poses,
    policy for a swap, closed for a swapped-in path); sorted by at."""
    from .config import ConfigError

    out = []
    for i, ch in enumerate(changes):
        where = f"[[path.changes]] {i}"
        if not isinstance(ch, dict):
            raise ConfigError(f"{where} must be a table")
        known = {"at", "points", "orientations", "mode", "policy", "closed"}
        unknown = set(ch) - known
        if unknown:
            raise ConfigError(f"{where}: unknown key {sorted(unknown)[0]!r}; known: {', '.join(sorted(known))}")
        for key in ("at", "points", "mode"):
            if key not in ch:
                raise ConfigError(f"{where} needs {key!r}")
        if ch["mode"] not in MODES:
            raise ConfigError(f"{where}: mode = {ch['mode']!r} must be \"swap\" or \"extend\"")
        if has_orientation and "orientations" not in ch:
            raise ConfigError(f"{where}: this robot's path is a pose path: give orientations for the points")
        if not has_orientation and "orientations" in ch:
            raise ConfigError(f"{where}: this robot has no orientation output: no orientations")
        if ch.get("policy", "keep") not in ("keep", "reset"):
            raise ConfigError(f"{where}: policy = {ch['policy']!r} must be \"keep\" or \"reset\"")
        if ch["mode"] == "extend" and ("closed" in ch or "policy" in ch):
            raise ConfigError(f"{where}: closed and policy are for mode = \"swap\"")
        out.append(dict(ch))
    return sorted(out, key=lambda c: c["at"])


def build_swap_path(ch: dict) -> Path:
    if "orientations" in ch:
        return Path.from_poses(ch["points"], ch["orientations"], ch.get("closed", False))
    return Path.from_points(ch["points"], ch.get("closed", False))


def final_length(path: Path, changes: list[dict]) -> float:
    """Arc length at the end of the path the run ends on (the reference must stay within it)."""
    p = path
    for ch in changes:
        if ch["mode"] == "swap":
            p = build_swap_path(ch)
        else:  # the window's end is the whole path's end: arc lengths are absolute
            p = p.drop_before(p.knots[-2], keep=1).extend(ch["points"], ch.get("orientations"))
    return p.eta1_end


class ChangeSchedule:
    """Applies the changes of a run in the loop; records what happened (the log's path_*)."""

    def __init__(self, changes: list[dict], ctrl, reference: TangentialReference, Ts: float):
        self.pending = list(changes)
        self.ctrl, self.ref, self.Ts = ctrl, reference, Ts
        self.events = []  # (t, mode, eta1 before, eta1 after, frame)
        self.paths = [ctrl.path]  # every path followed, extensions included without dropping (figures)

    def apply(self, k: int, q, last_eta1: float, last_ref: float) -> None:
        t = k * self.Ts
        while self.pending and t >= self.pending[0]["at"] - 1e-12:
            ch = self.pending.pop(0)
            if ch["mode"] == "swap":
                path = build_swap_path(ch)
                info = self.ctrl.set_path(path, policy=ch.get("policy", "keep"), q=q)
                self.ref.restart(t, info["eta1"], last_eta1 - last_ref)
                if not path.closed and self.ref.end() > path.eta1_end:
                    self.ref.retarget(path.eta1_end - END_MARGIN, t)
                self.events.append((t, "swap", info["eta1_old"], info["eta1"], info["frame"]))
                self.paths.append(path)
            else:
                self.ctrl.extend_path(ch["points"], ch.get("orientations"))
                self.events.append((t, "extend", last_eta1, last_eta1, "kept"))
                try:  # the whole extended path, for the figures only
                    self.paths[-1] = self.paths[-1].extend(ch["points"], ch.get("orientations"))
                except PfcgenError:
                    pass

    def check_reference(self, t: float, eta1_ref: float) -> None:
        p = self.ctrl.path
        if not p.closed and eta1_ref > p.eta1_end + 1e-9:
            raise PfcgenError(f"at t = {t:.3f} s the tangential reference ({eta1_ref:.4f} m) has passed the end of "
                              f"the path ({p.eta1_end:.4f} m) before the next extension: teach faster or move slower")

    def log(self, log: dict, samples: int = 400) -> None:
        """path_versions (n, 4): [version, x, y, z] samples of every path followed (an extended path
        as a whole); path_change_t, path_change_mode (0 swap, 1 extend), path_change_eta1 (before,
        after), path_final_points (the taught points of the last version)."""
        rows = []
        for v, p in enumerate(self.paths):
            _, pts = p.sample(max(samples, 8 * p.n_seg))
            rows.append(np.column_stack([np.full(len(pts), v), pts]))
        log["path_versions"] = np.vstack(rows)
        log["path_change_t"] = np.array([e[0] for e in self.events])
        log["path_change_mode"] = np.array([MODES.index(e[1]) for e in self.events])
        log["path_change_eta1"] = np.array([(e[2], e[3]) for e in self.events]).reshape(-1, 2)
        log["path_final_points"] = self.paths[-1].points


# -- the shipped experiments: runtime/configs/{delta,ur5}_path_{swap,stream}.toml -------------------

SWAP_SHIFT = (0.003, -0.002, 0.002)  # m: the re-measured seam against the taught one
STREAM_PIECES, STREAM_POINTS = 20, 61  # the seam taught in 20 pieces: 4 points, then 19 x 3
STREAM_SPEED = 0.05  # m/s along the seam, constant while the pieces arrive


def _delta_seam(n):
    s = np.linspace(0.0, 1.0, n)
    return np.stack([-0.10 + 0.20 * s, 0.05 * np.sin(2 * np.pi * s), 0.11 + 0.02 * s], axis=1)


def _arm_seam(robot, n):
    from .simulate_arm import _pose_keys

    s = np.linspace(0.0, 1.0, n)
    offsets = np.stack([-0.06 * np.sin(np.pi * s), 0.32 * (s - 0.5), 0.08 * np.sin(1.5 * np.pi * s)], 1)
    return _pose_keys(robot, offsets, turn=100.0 * s, tilt=25.0 * np.sin(np.pi * s), s=s)


def demo_configs(robot_name: str) -> dict:
    """{"swap": cfg, "stream": cfg} for pfcgen simulate free-space --robot robot_name."""
    from .robot import load_robot

    robot = load_robot(robot_name)
    arm = robot.family == "urdf_arm"
    rnd = lambda a: np.round(np.asarray(a, dtype=float), 9).tolist()
    if arm:
        from .simulate_arm import experiments

        base = experiments(robot)["free-space"]["path"]
        pts, quats = base["points"], base["orientations"]
        swap = {"path": {"changes": [{"at": 2.5, "mode": "swap", "points": rnd(np.array(pts) + SWAP_SHIFT),
                                      "orientations": rnd(quats)}]}}
        P, Q = _arm_seam(robot, STREAM_POINTS)
        P, Q = np.array(P), np.array(Q)
    else:
        from .simulate import COMPLEX_PATH

        swap = {"path": {"changes": [{"at": 2.0, "mode": "swap",
                                      "points": rnd(np.array(COMPLEX_PATH) + SWAP_SHIFT)}]}}
        P, Q = _delta_seam(STREAM_POINTS), None
    from .path import Path

    full = Path.from_poses(P, Q) if arm else Path.from_points(P)
    length = full.length
    # s between two pieces: the taught end grows a little faster than the robot moves
    period = round(0.85 * length / STREAM_PIECES / STREAM_SPEED, 2)
    cuts = [0, 4] + [4 + 3 * j for j in range(1, STREAM_PIECES)]
    first = {"points": rnd(P[:4]), "closed": False}
    if arm:
        first["orientations"] = rnd(Q[:4])
    changes = []
    for j in range(1, STREAM_PIECES):
        ch = {"at": round(period * j, 6), "mode": "extend", "points": rnd(P[cuts[j]:cuts[j + 1]])}
        if arm:
            ch["orientations"] = rnd(Q[cuts[j]:cuts[j + 1]])
        changes.append(ch)
    first["changes"] = changes
    stream = {"path": first,
              "reference": {"start": 0.005, "end": round(length - 0.01, 4), "v_max": STREAM_SPEED, "t_acc": 0.3,
                            "t_start": 0.3},
              "initial": {"offset": [0.0, 0.0, 0.0], "velocity": 0.0},
              "simulation": {"duration": round(0.6 + 0.3 + (length - 0.015) / STREAM_SPEED + 0.5, 1)}}
    if arm:
        stream["initial"]["rotation_offset"] = [0.0, 0.0, 0.0]
    return {"swap": swap, "stream": stream}


def _toml(cfg: dict, header: str) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, list):
            if v and isinstance(v[0], list):
                return "[\n" + "".join(f"    {val(x)},\n" for x in v) + "]"
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)

    out = [header]
    for section, body in cfg.items():
        plain = {k: v for k, v in body.items() if k != "changes"}
        if plain or "changes" not in body:
            out.append(f"[{section}]")
            out += [f"{k} = {val(v)}" for k, v in plain.items()]
            out.append("")
        for ch in body.get("changes", []):
            out.append(f"[[{section}.changes]]")
            out += [f"{k} = {val(v)}" for k, v in ch.items()]
            out.append("")
    return "\n".join(out)


def write_demo_configs(folder) -> list:
    from pathlib import Path as FsPath

    files = []
    for robot in ("delta", "ur5"):
        cfgs = demo_configs(robot)
        notes = {"swap": f"# A swap mid-motion ({robot}, pfcgen simulate free-space --robot {robot}): the seam re-measured "
                         f"{[1e3 * s for s in SWAP_SHIFT]} mm away;\n# the controller moves onto the new path, the "
                         "reference restarts on it without a jump.\n",
                 "stream": f"# A seam taught in {STREAM_PIECES} pieces while the robot ({robot}) moves along it at "
                           f"{STREAM_SPEED} m/s:\n# the first 4 points, then 3 more every "
                           f"{cfgs['stream']['path']['changes'][0]['at']} s (Path.extend behind the end, passed "
                           "segments dropped).\n"}
        for kind, cfg in cfgs.items():
            f = FsPath(folder) / f"{robot}_path_{kind}.toml"
            f.write_text(_toml(cfg, notes[kind] + "# Written by `python -m pfcgen.runtime.path_changes CONFIG_DIR`.\n"))
            files.append(f)
    return files


if __name__ == "__main__":
    import sys

    for f in write_demo_configs(sys.argv[1] if len(sys.argv) > 1 else "runtime/configs"):
        print(f)
