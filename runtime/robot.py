"""The DELTA robot through its generated functions: kinematics, dynamics, workspace."""
from __future__ import annotations

import numpy as np

from .library import CFunction, Layout, PfcgenError, meta

WORKSPACE_COND_MAX = 15.0
_WORKSPACE_CACHE: dict = {}  # the workspace depends on the compiled geometry only


class WorkspaceError(PfcgenError):
    pass


class DeltaRobot:
    """Nominal DELTA robot (Sec. V-A). `params` may override entries of p_robot by name."""

    def __init__(self, **params):
        self.layout = Layout("p_robot")
        self.p = self.layout.vector(params, "robot parameter")
        self.geometry = {k: v["value"] for k, v in meta()["geometry"].items()}
        self._fk = CFunction("fk")
        self._ik = CFunction("ik")
        self._J = CFunction("jacobian")
        self._Jd = CFunction("Jdot_dq")
        self._D = CFunction("mass_matrix")
        self._n = CFunction("bias")
        self._ddq = CFunction("ddq")

    def with_params(self, **params) -> "DeltaRobot":
        merged = self.layout.as_dict(self.p)
        merged.update(params)
        return DeltaRobot(**merged)

    def fk(self, q) -> np.ndarray:
        y, valid = self._fk.evaluate(q)
        if valid[0] < 0:
            raise PfcgenError(f"forward kinematics has no solution for q = {np.asarray(q).tolist()}")
        return y

    def ik(self, y) -> np.ndarray:
        q, valid = self._ik.evaluate(y)
        if valid[0] < 0:
            raise PfcgenError(f"the point y = {np.asarray(y).tolist()} is out of reach of the arms")
        return q

    def jacobian(self, q) -> np.ndarray:
        return self._J.evaluate(q)[0].reshape(3, 3, order="F")

    def jdot_dq(self, q, dq) -> np.ndarray:
        return self._Jd.evaluate(q, dq)[0]

    def mass_matrix(self, q) -> np.ndarray:
        return self._D.evaluate(q, self.p)[0].reshape(3, 3, order="F")

    def bias(self, q, dq) -> np.ndarray:
        """n(q, dq) = C dq + g + tau_f of (1a)."""
        return self._n.evaluate(q, dq, self.p)[0]

    def ddq(self, q, dq, tau, f_ext=(0.0, 0.0, 0.0)) -> np.ndarray:
        return self._ddq.evaluate(q, dq, tau, f_ext, self.p)[0]

    # -- workspace --------------------------------------------------------------------------
    def reachable(self, y) -> tuple[bool, str]:
        """Within the stroke, arms reachable and cond(J) < WORKSPACE_COND_MAX."""
        q, valid = self._ik.evaluate(y)
        if valid[0] < 0:
            return False, "out of reach of the arms"
        lo, hi = self.geometry["q_min"], self.geometry["q_max"]
        if np.any(q < lo) or np.any(q > hi):
            return False, f"drive stroke [{lo}, {hi}] m exceeded (q = {np.round(q, 4).tolist()})"
        c = np.linalg.cond(self.jacobian(q))
        if not c < WORKSPACE_COND_MAX:
            return False, f"cond(J) = {c:.1f} >= {WORKSPACE_COND_MAX}"
        return True, ""

    def workspace(self, dz=0.005, dr=0.005) -> dict:
        key = (dz, dr)
        if key not in _WORKSPACE_CACHE:
            _WORKSPACE_CACHE[key] = self._workspace(dz, dr)
        return dict(_WORKSPACE_CACHE[key])

    def _workspace(self, dz, dr) -> dict:
        """The workspace: a vertical cylinder on the z axis (centre, radius, height) inside which
        every checked point (rings of 24 points at every dz, dr) is reachable within the stroke
        with cond(J) < WORKSPACE_COND_MAX. Of all such cylinders the one with the largest
        min(radius, height) is taken; the radius keeps a margin of 2 dr."""
        angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        zs = np.arange(-0.3, 0.5 + dz / 2, dz)
        R = np.zeros(len(zs))  # largest reachable disc radius at each height
        for k, z in enumerate(zs):
            if not self.reachable((0.0, 0.0, z))[0]:
                continue
            r = 0.0
            while r < 0.5 and all(self.reachable(((r + dr) * np.cos(a), (r + dr) * np.sin(a), z))[0] for a in angles):
                r += dr
            R[k] = r
        best = None
        for a in range(len(zs)):
            rmin = np.inf
            for b in range(a, len(zs)):
                rmin = min(rmin, R[b])
                if rmin <= 2 * dr:
                    break
                h = zs[b] - zs[a]
                score = (min(rmin - 2 * dr, h), (rmin - 2 * dr) ** 2 * h)
                if best is None or score > best[0]:
                    best = (score, zs[a], zs[b], rmin - 2 * dr)
        if best is None:
            raise PfcgenError("no reachable cylinder found on the z axis")
        _, z_lo, z_hi, r = best
        return {"centre": [0.0, 0.0, round(float((z_lo + z_hi) / 2), 4)], "radius": round(float(r), 4),
                "height": round(float(z_hi - z_lo), 4), "cond_max": WORKSPACE_COND_MAX}

    def in_workspace(self, y, ws=None) -> bool:
        ws = ws or self.workspace()
        c = np.asarray(ws["centre"])
        d = np.asarray(y) - c
        return bool(np.hypot(d[0], d[1]) <= ws["radius"] and abs(d[2]) <= ws["height"] / 2)

    def check_path(self, path, samples: int = 200) -> None:
        """Raise WorkspaceError naming the first taught point outside the workspace cylinder,
        or the first of `samples` points of the spline that is not reachable."""
        ws = self.workspace()
        for i, p in enumerate(path.points):
            if not self.in_workspace(p, ws):
                raise WorkspaceError(f"path point {i} = {np.round(p, 4).tolist()} is outside the workspace "
                                     f"(cylinder centre {ws['centre']}, radius {ws['radius']} m, "
                                     f"height {ws['height']} m)")
        th, pts = path.sample(samples)
        for t, p in zip(th, pts):
            ok, why = self.reachable(p)
            if not ok:
                raise WorkspaceError(f"the path at theta = {t:.4f} ({np.round(p, 4).tolist()}) is not reachable: {why}")
