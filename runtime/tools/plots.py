"""Figures like the paper's: Fig. 4/6 (path and output in 3-D), Fig. 5/7 (signals)."""
from __future__ import annotations

from pathlib import Path as FsPath

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..sim.summary import joint_limit_distance  # noqa: E402


def _path3d(log, title, ax=None, extra=None):
    fig = None
    if ax is None:
        fig = plt.figure(figsize=(6.5, 5.5))
        ax = fig.add_subplot(projection="3d")
    P = log["path_samples"]
    ax.plot(P[:, 0], P[:, 1], P[:, 2], "k--", lw=1.2, label=r"path $\gamma$")
    pts = log["path_points"]
    ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=10, c="k", label="taught points")
    if extra is not None:
        extra(ax)
    y = log["y"]
    ax.plot(y[:, 0], y[:, 1], y[:, 2], "C0", lw=1.6, label="output $y$")
    ax.scatter(*y[0], c="C3", s=25, label="start")
    pts_all = np.vstack([P, y])
    centre = (pts_all.max(axis=0) + pts_all.min(axis=0)) / 2
    half = max(np.max(pts_all.max(axis=0) - pts_all.min(axis=0)) / 2, 0.01)
    for set_lim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        set_lim(c - half, c + half)  # equal scales: no exaggerated axis
    ax.set_xlabel("x / m")
    ax.set_ylabel("y / m")
    ax.set_zlabel("z / m")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    return fig


def _save_path3d(fig, path) -> FsPath:
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def _tracking_panels(ax_eta, ax_xi, t, log) -> None:
    """eta1 against its reference, xi1 and xi3 in mm: the free-space runs' first panels."""
    ax_eta.plot(t, log["eta1"], label=r"$\eta_1$")
    ax_eta.plot(t, log["eta1_ref"], "--", label=r"$\eta_1^p$")
    ax_eta.set_ylabel("m")
    ax_xi.plot(t, 1e3 * log["xi1"], label=r"$\xi_1$")
    ax_xi.plot(t, 1e3 * log["xi3"], label=r"$\xi_3$")
    ax_xi.set_ylabel("mm")


def _xi_panel(ax, t, log) -> None:
    """xi1, xi3 and their compliant references xi1^p, xi3^p in mm."""
    ax.plot(t, 1e3 * log["xi1"], label=r"$\xi_1$")
    ax.plot(t, 1e3 * log["xi1_p"], "--", label=r"$\xi_1^p$")
    ax.plot(t, 1e3 * log["xi3"], label=r"$\xi_3$")
    ax.plot(t, 1e3 * log["xi3_p"], "--", label=r"$\xi_3^p$")
    ax.set_ylabel("mm")


def _joint_panels(ax_q, ax_dq, ax_tau, t, log, tau_label: str, units: tuple[str, str, str]) -> None:
    """q, dq and tau of every joint (tau_label: the LaTeX of tau_i with {i} for the joint's number)."""
    for i in range(log["q"].shape[1]):
        ax_q.plot(t, log["q"][:, i], label=f"$q_{i + 1}$")
        ax_dq.plot(t, log["dq"][:, i], label=rf"$\dot q_{i + 1}$")
        ax_tau.plot(t, log["tau"][:, i], label=tau_label.format(i=i + 1))
    for a, unit in zip((ax_q, ax_dq, ax_tau), units):
        a.set_ylabel(unit)


def _save_signals(fig, ax, title, path) -> FsPath:
    for a in ax.ravel():
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="best")
    for a in ax[-1]:
        a.set_xlabel("t / s")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def free_space_figures(log: dict, outdir) -> list[FsPath]:
    out = FsPath(outdir)
    out.mkdir(parents=True, exist_ok=True)
    files = [_save_path3d(_path3d(log, "Path following in free space (cf. Fig. 4)"), out / "fig4_path_3d.png")]
    t = log["t"]
    fig, ax = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    _tracking_panels(ax[0, 0], ax[1, 0], t, log)
    for i, lab in enumerate((r"$v_\parallel$", r"$v_\perp$", r"$v_{\perp 2}$")):
        ax[2, 0].plot(t, log["v"][:, i], label=lab)
    ax[2, 0].set_ylabel(r"m/s$^2$")
    _joint_panels(ax[0, 1], ax[1, 1], ax[2, 1], t, log, r"$\tau_{{q,{i}}}$", ("m", "m/s", "N"))
    files.append(_save_signals(fig, ax, "Path following in free space (cf. Fig. 5)", out / "fig5_signals.png"))
    return files


def compliance_figures(log: dict, outdir) -> list[FsPath]:
    out = FsPath(outdir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    d = np.asarray(log["displacement"])

    def notch(ax):
        P = log["path_samples"] + d
        ax.plot(P[:, 0], P[:, 1], P[:, 2], color="C2", lw=3, alpha=0.5, label="notch (displaced)")

    fig = _path3d(log, "Compliant path following in a displaced notch (cf. Fig. 6)", extra=notch)
    files.append(_save_path3d(fig, out / "fig6_path_3d.png"))

    t = log["t"]
    fig, ax = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    ax[0, 0].plot(t, log["eta1_d"], "--", label=r"$\eta_1^d$")
    ax[0, 0].plot(t, log["eta1_p"], label=r"$\eta_1^p$")
    ax[0, 0].plot(t, log["eta1"], ":", label=r"$\eta_1$")
    ax[0, 0].set_ylabel("m")
    _xi_panel(ax[1, 0], t, log)
    ax[2, 0].plot(t, 1e3 * (log["xi1"] - log["xi1_p"]), label=r"$\xi_1 - \xi_1^p$")
    ax[2, 0].plot(t, 1e3 * (log["xi3"] - log["xi3_p"]), label=r"$\xi_3 - \xi_3^p$")
    ax[2, 0].plot(t, 1e3 * (log["eta1"] - log["eta1_p"]), label=r"$\eta_1 - \eta_1^p$")
    ax[2, 0].set_ylabel("inner-loop error / mm")
    for i, lab in enumerate((r"$\tau_\parallel$", r"$\tau_\perp$", r"$\tau_{\perp 2}$")):
        ax[0, 1].plot(t, log["f_proj"][:, i], label=lab)
    ax[0, 1].set_ylabel("projected force / N")
    ax[1, 1].plot(t, np.linalg.norm(log["f_contact"], axis=1), label=r"$|f_{contact}|$")
    ax[1, 1].plot(t, np.linalg.norm(log["f_meas"], axis=1), "--", label=r"$|f_{meas}|$ (sensor)")
    ax[1, 1].set_ylabel("N")
    for i in range(3):
        ax[2, 1].plot(t, log["tau"][:, i], label=rf"$\tau_{{q,{i + 1}}}$")
    ax[2, 1].set_ylabel("drive force / N")
    files.append(_save_signals(fig, ax, "Compliant path following (cf. Fig. 7)", out / "fig7_signals.png"))
    return files


def figures(experiment: str, log: dict, outdir) -> list[FsPath]:
    if "path_change_t" in log:  # [[path.changes]]: the change figure, then the experiment's own
        return path_change_figures(log, outdir) + _experiment_figures(experiment, log, outdir)
    return _experiment_figures(experiment, log, outdir)


def _experiment_figures(experiment: str, log: dict, outdir) -> list[FsPath]:
    if "rot_error" in log:  # an arm with orientation
        return (arm_free_space_figures if experiment == "free-space" else arm_compliance_figures)(log, outdir)
    if experiment == "free-space":
        return free_space_figures(log, outdir)
    return compliance_figures(log, outdir)


# -- arms with orientation ------------------------------------------------------------------------

def _tool_frames(ax, positions, rotations, scale, every=1, alpha=1.0, label=None):
    """Tool frames (x red, y green, z blue) at positions with rotations."""
    for k, (p, R) in enumerate(zip(positions[::every], rotations[::every])):
        for i, col in enumerate(("C3", "C2", "C0")):
            a = p + scale * R[:, i]
            ax.plot([p[0], a[0]], [p[1], a[1]], [p[2], a[2]], color=col, lw=1.2, alpha=alpha,
                    label=(label if (k == 0 and i == 2) else None))


def _arm_path3d(log, title, extra=None):
    P, Rs = log["path_samples"], log["path_rotations"]
    size = float(np.max(P.max(axis=0) - P.min(axis=0)))

    def frames(ax):
        _tool_frames(ax, P, Rs, 0.08 * size, every=max(1, len(P) // 12), label=r"taught frames $\sigma_R$")
        q_rows = log["tool_R"]
        idx = np.linspace(0, len(log["y"]) - 1, len(q_rows)).astype(int)
        _tool_frames(ax, log["y"][idx][:: 4], q_rows[:: 4], 0.05 * size, alpha=0.45, label="tool frames")
        if extra is not None:
            extra(ax)
    return _path3d(log, title, extra=frames)


def _rotational_panels(ax_err, ax_zeta, t, log):
    ax_err.plot(t, np.degrees(log["rot_error"]), label=r"angle of $\sigma_R(\theta^*)^T R_e$")
    ax_err.set_ylabel("rotation error / deg")
    for i, lab in enumerate(("x", "y", "z")):
        ax_zeta.plot(t, np.degrees(log["zeta"][:, i]), label=rf"$\zeta_{{1,{lab}}}$")
    ax_zeta.set_ylabel(r"$\zeta_1$ / deg")


def joint_figure(log: dict, path, title: str) -> FsPath:
    """Each joint's distance to its nearer URDF limit and, for a 7-joint arm, the extra output y_n
    against its reference."""
    t = log["t"]
    rows = 2 if "redundancy" in log else 1
    fig, ax = plt.subplots(rows, 1, figsize=(8, 3.2 * rows), sharex=True, squeeze=False)
    d = np.degrees(joint_limit_distance(log))
    for i in range(d.shape[1]):
        ax[0, 0].plot(t, d[:, i], label=f"joint {i + 1}")
    ax[0, 0].set_ylabel("distance to limit / deg")
    ax[0, 0].set_ylim(bottom=0.0)
    if rows == 2:
        ax[1, 0].plot(t, log["redundancy_ref"], "--", label=r"$y_n^{ref}$")
        ax[1, 0].plot(t, log["redundancy"], label=r"$y_n$")
        ax[1, 0].set_ylabel("extra output / rad")
    return _save_signals(fig, ax, title, path)


def arm_free_space_figures(log: dict, outdir) -> list[FsPath]:
    out = FsPath(outdir)
    out.mkdir(parents=True, exist_ok=True)
    fig = _arm_path3d(log, f"Pose path following in free space, {log['robot']} (cf. Fig. 4)")
    files = [_save_path3d(fig, out / "fig4_path_3d.png")]
    t = log["t"]
    fig, ax = plt.subplots(4, 2, figsize=(11, 10), sharex=True)
    _tracking_panels(ax[0, 0], ax[1, 0], t, log)
    _rotational_panels(ax[2, 0], ax[3, 0], t, log)
    _joint_panels(ax[0, 1], ax[1, 1], ax[2, 1], t, log, r"$\tau_{i}$", ("rad", "rad/s", "N m"))
    for i, lab in enumerate((r"$v_{r,x}$", r"$v_{r,y}$", r"$v_{r,z}$")):
        ax[3, 1].plot(t, log["v_r"][:, i], label=lab)
    ax[3, 1].set_ylabel(r"rad/s$^2$")
    files.append(_save_signals(fig, ax, f"Pose path following in free space, {log['robot']} (cf. Fig. 5)",
                               out / "fig5_signals.png"))
    if "q_lower" in log:
        files.append(joint_figure(log, out / "joints.png", f"Joints in free space, {log['robot']}"))
    return files


def arm_compliance_figures(log: dict, outdir) -> list[FsPath]:
    out = FsPath(outdir)
    out.mkdir(parents=True, exist_ok=True)
    n, p0 = log["plate_normal"] / np.linalg.norm(log["plate_normal"]), log["plate_point"]

    def plate(ax):
        P = log["path_samples"]
        u = P[-1] - P[0]
        u = u - (u @ n) * n
        u /= np.linalg.norm(u)
        w = np.cross(n, u)
        L, W = 0.6 * np.linalg.norm(P[-1] - P[0]), 0.05
        c = p0
        corners = np.array([c + a * L * u + b * W * w for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))])
        ax.plot(corners[:, 0], corners[:, 1], corners[:, 2], color="C2", lw=2, alpha=0.7,
                label="plate (displaced, tilted)")

    fig = _arm_path3d(log, f"Compliant pose path following on a plate, {log['robot']} (cf. Fig. 6)", extra=plate)
    files = [_save_path3d(fig, out / "fig6_path_3d.png")]
    t = log["t"]
    fig, ax = plt.subplots(4, 2, figsize=(11, 10), sharex=True)
    ax[0, 0].plot(t, log["eta1_d"], "--", label=r"$\eta_1^d$")
    ax[0, 0].plot(t, log["eta1"], label=r"$\eta_1$")
    ax[0, 0].set_ylabel("m")
    _xi_panel(ax[1, 0], t, log)
    _rotational_panels(ax[2, 0], ax[3, 0], t, log)
    for i, lab in enumerate(("x", "y", "z")):
        ax[3, 0].plot(t, np.degrees(log["zeta_p"][:, i]), "--", label=rf"$\zeta^p_{{1,{lab}}}$")
    ax[0, 1].plot(t, np.linalg.norm(log["f_contact"][:, :3], axis=1), label=r"$|f_{contact}|$")
    ax[0, 1].set_ylabel("contact force / N")
    ax[1, 1].plot(t, np.linalg.norm(log["f_contact"][:, 3:], axis=1), label=r"$|\mu_{contact}|$ at the tool")
    ax[1, 1].set_ylabel("contact torque / N m")
    for i, lab in enumerate((r"$\tau_\parallel$", r"$\tau_\perp$", r"$\tau_{\perp 2}$")):
        ax[2, 1].plot(t, log["f_proj"][:, i], label=lab)
    ax[2, 1].set_ylabel("projected force / N")
    for i, lab in enumerate(("x", "y", "z")):
        ax[3, 1].plot(t, log["f_proj_r"][:, i], label=rf"$\tau_{{r,{lab}}}$")
    ax[3, 1].set_ylabel("projected torque / N m")
    files.append(_save_signals(fig, ax, f"Compliant pose path following, {log['robot']} (cf. Fig. 7)",
                               out / "fig7_signals.png"))
    if "q_lower" in log:
        files.append(joint_figure(log, out / "joints.png", f"Joints on the plate, {log['robot']}"))
    return files


# -- paths that change while the robot moves ([[path.changes]]) -----------------------------------

def path_change_figures(log: dict, outdir) -> list[FsPath]:
    """One figure: the path versions and the output in 3-D, eta1 and its reference, the
    transversal errors (log scale after a swap), the drive forces; change times as lines."""
    out = FsPath(outdir)
    out.mkdir(parents=True, exist_ok=True)
    t, tc, modes = log["t"], log["path_change_t"], log["path_change_mode"]
    swap = bool(np.any(modes == 0))
    fig = plt.figure(figsize=(12, 8.5))
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    V = log["path_versions"]
    versions = np.unique(V[:, 0]).astype(int)
    for v in versions:
        P = V[V[:, 0] == v, 1:]
        style = ("k--" if v < versions[-1] else "C2-") if swap else "k--"
        label = ("taught path" if v == 0 else "new path") if swap else "path, as extended"
        ax3.plot(P[:, 0], P[:, 1], P[:, 2], style, lw=1.2, label=label)
    pts = log["path_final_points"]
    ax3.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=6, c="k", label="taught points")
    y = log["y"]
    ax3.plot(y[:, 0], y[:, 1], y[:, 2], "C0", lw=1.4, label="output $y$")
    for tk in tc:
        k = min(int(np.searchsorted(t, tk)), len(t) - 1)
        ax3.scatter(*y[k], c="C3", s=14)
    allp = np.vstack([V[:, 1:], y])
    c, half = (allp.max(0) + allp.min(0)) / 2, max(np.max(allp.max(0) - allp.min(0)) / 2, 0.01)
    for set_lim, ci in zip((ax3.set_xlim, ax3.set_ylim, ax3.set_zlim), c):
        set_lim(ci - half, ci + half)
    ax3.set_xlabel("x / m")
    ax3.set_ylabel("y / m")
    ax3.set_zlabel("z / m")
    ax3.legend(loc="upper left", fontsize=7)
    ax = [fig.add_subplot(2, 2, i) for i in (2, 3, 4)]
    ax[0].plot(t, log["eta1"], label=r"$\eta_1$")
    ax[0].plot(t, log["eta1_ref"], "--", label=r"$\eta_1^p$")
    ax[0].set_ylabel("m")
    if swap:
        ax[1].semilogy(t, 1e3 * np.abs(log["xi1"]) + 1e-9, label=r"$|\xi_1|$")
        ax[1].semilogy(t, 1e3 * np.abs(log["xi3"]) + 1e-9, label=r"$|\xi_3|$")
        ax[1].set_ylim(1e-5, 20)
    else:
        ax[1].plot(t, 1e3 * log["xi1"], label=r"$\xi_1$")
        ax[1].plot(t, 1e3 * log["xi3"], label=r"$\xi_3$")
    ax[1].set_ylabel("mm")
    for i in range(log["tau"].shape[1]):
        ax[2].plot(t, log["tau"][:, i], lw=1, label=rf"$\tau_{{{i + 1}}}$")
    ax[2].set_ylabel("N" if log["tau"].shape[1] == 3 else "N, N m")
    for a in ax:
        for k, tk in enumerate(tc):
            a.axvline(tk, color="C3" if modes[k] == 0 else "0.7", lw=0.8, ls=":",
                      label=("swap" if modes[k] == 0 else "extension") if k == 0 else None)
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="best", ncol=2)
        a.set_xlabel("t / s")
    robot = str(log.get("robot", "delta"))
    kind = "a swap to a re-measured seam" if swap else f"a seam taught in {len(tc) + 1} pieces while moving"
    fig.suptitle(f"Path change while moving, {robot}: {kind}")
    fig.tight_layout()
    f = out / "path_changes.png"
    fig.savefig(f, dpi=100)
    plt.close(fig)
    return [f]
