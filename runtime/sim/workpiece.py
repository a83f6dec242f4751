"""The polishing experiment's workpieces and set-up, shared by the robot families: a plane, a
cylinder (a pipe) or a sphere, taught touching the path's middle (the DELTA's ball, or an arm's
face), displaced and tilted against it (unknown to the controller), which may end ([workpiece]
extent). The generated plants take the contact from the signed distance to that surface
(codegen/workpiece.py).

`pfcgen simulate polishing` presses with a set force along a straight path on such a plane, in
force mode; the same run in compliance mode (the impedance alone) shows the force spread."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError

NO_END = 1e3  # m: the generated plants' default extent (codegen/workpiece.py)
SHAPES = {"plane": 1.0, "cylinder": 2.0, "sphere": 3.0}  # the p_contact entry `shape` (codegen/workpiece.py)
SHAPE_KEYS = {"plane": (), "cylinder": ("radius", "axis"), "sphere": ("radius",)}  # beyond the common keys


def shape_keys(wp: dict, common: tuple, what: str) -> str:
    """The shape of [workpiece] (default: a plane); a key its shape does not take is a one-line error
    naming the keys it does (`common` + the shape's own; `what`: e.g. "the arm's")."""
    shape = wp.get("shape", "plane")
    if shape not in SHAPES:
        raise ConfigError(f"[workpiece] shape = {shape!r}: {what} workpiece is one of "
                          f"{', '.join(repr(s) for s in SHAPES)}")
    keys = tuple(common) + SHAPE_KEYS[shape]
    unknown = set(wp) - set(keys) - {"shape"}
    if unknown:
        raise ConfigError(f"[workpiece] {', '.join(sorted(unknown))}: not a parameter of {what} {shape} "
                          f"({', '.join(('shape',) + keys)})")
    return shape


def set_surface(p: np.ndarray, lay, wp: dict, path, point, normal, robot: str) -> None:
    """shape, plane_point / plate_point, *_normal, radius, axis of p_contact: the workpiece taught
    touching `point` with outward `normal` (a cylinder's axis default: the path's direction at its
    middle), tilted about that point and displaced; it may end ([workpiece] extent)."""
    shape = wp.get("shape", "plane")
    names = [n for n in ("plane_point", "plate_point") if n in lay.entries]
    if shape != "plane" and "radius" not in lay.entries:
        raise ConfigError(f"[workpiece] shape = \"{shape}\": robot {robot}'s library was generated without it: run "
                          "`pfcgen generate` and `pfcgen build` again")
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    R = Rotation.from_rotvec(wp.get("tilt", [0.0, 0.0, 0.0])).as_matrix()
    p[lay.slice(names[0])] = np.asarray(point, float) + np.asarray(wp.get("displacement", [0.0, 0.0, 0.0]), float)
    p[lay.slice(names[0].replace("point", "normal"))] = R @ normal
    if "shape" in lay.entries:
        p[lay.index("shape")] = SHAPES[shape]
    if shape != "plane":
        p[lay.index("radius")] = wp.get("radius", p[lay.index("radius")])
    if shape == "cylinder":
        p[lay.slice("axis")] = R @ cylinder_axis(wp, path, n)
    set_extent(p, lay, wp, path, R @ normal)


def cylinder_axis(wp: dict, path, n: np.ndarray) -> np.ndarray:
    """[workpiece] axis (default: the path's direction at its middle) made normal to the surface's
    normal n; one along n is a one-line error."""
    given = "axis" in wp
    a = np.asarray(wp["axis"], float) if given else path.evaluate(0.5 * (path.theta_0 + path.theta_end), 1)
    a_t = a - (a @ n) * n
    if not np.linalg.norm(a_t) > 1e-3 * np.linalg.norm(a):
        what = f"[workpiece] axis = {list(wp['axis'])}" if given else "the path's direction at its middle (the default axis)"
        raise ConfigError(f"{what} lies along the surface normal {np.round(n, 6).tolist()} where the cylinder "
                          "touches the path: give an axis across it")
    return a_t / np.linalg.norm(a_t)


def set_extent(p: np.ndarray, lay, wp: dict, path, normal) -> None:
    """[workpiece] extent: the material ends that far beyond the plane's point along the path's
    direction at its middle (in the plane)."""
    if "extent" not in wp:
        return
    theta_mid = 0.5 * (path.theta_0 + path.theta_end)
    t = path.evaluate(theta_mid, 1)
    n = normal / np.linalg.norm(normal)
    t = t - (t @ n) * n
    p[lay.slice("extent_dir")] = t / np.linalg.norm(t)
    p[lay.index("extent")] = wp["extent"]


def straight_line(start, end, n: int = 7) -> list:
    """n taught points on the segment from start to end."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    return ((1 - s) * np.asarray(start, float) + s * np.asarray(end, float)).tolist()


def polishing_config(points, orientations=None, force=5.0, direction=(0.0, 0.0, -1.0), workpiece=None,
                     length=None) -> dict:
    """The polishing run: approach, then along the middle of the path at 0.05 m/s while pressing."""
    path = {"points": points, "closed": False}
    if orientations is not None:
        path["orientations"] = orientations
    L = length if length is not None else float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    return {
        "path": path,
        "reference": {"start": 0.02, "end": round(L - 0.02, 6), "v_max": 0.05, "t_acc": 0.3, "t_start": 0.8},
        "initial": {"offset": [0.0, 0.0, 0.0], "velocity": 0.0},
        "gains": {},
        "simulation": {"duration": round(0.8 + (L - 0.04) / 0.05 + 0.3 + 0.4, 3), "Ts": 1e-3},
        "control": {"mode": "force"},
        "force": {"magnitude": force, "direction": list(direction), "approach_speed": 0.02, "max_deviation": 0.02},
        "impedance": {"zeta": 5.0},
        "workpiece": dict(workpiece or {}),
        "sensor": {"noise": 0.0, "cutoff": 200.0, "seed": 0},
    }
