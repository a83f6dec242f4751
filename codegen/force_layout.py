"""The entries of force mode in the step's layouts (pure Python, read by codegen/layout.py).

Force mode tracks a set contact force f_d along one direction n_f of the normal plane
(codegen/force.py): the impedance row (35) of that direction with k = 0 and f_d on its
right-hand side, plus an integral of the force error. These entries are appended to the
controller parameters, the state and the diagnostics, so every earlier offset stays.
"""
from __future__ import annotations

MODE_FORCE = 2.0
F_CONTACT, T_LOST, F_MAX = 1.0, 0.01, 50.0  # defaults: contact threshold (N), time below it (s), limit (N)
FORCE_KI = 30.0  # 1/s: the integral gain of the force error (tests/test_force.py measures with and without)
PROFILE_COEF = 5  # coefficients per path segment of the force profile: (theta - theta_s)^0..4, as path_coeffs
PROFILE_FLAG = "force_profile"  # p_ctrl's switch to the profile
PROFILE_TABLE = "f_profile"  # p_ctrl from this entry on (its end): not in the input guard's sum, checked where read


def control_entries(Entry, nseg_max: int) -> list:
    """p_ctrl's force-mode parameters (Entry: layout.Entry); the profile table last (the step reads
    one segment of it, codegen/step.py)."""
    return [
        Entry("f_d", 1, 5.0, "N", "force mode: the set contact force along the force direction, > 0"),
        Entry("force_dir", 3, (0.0, 0.0, -1.0), "-",
              "force mode: the world direction the tool presses along, projected onto the normal plane at theta*"),
        Entry("force_tool_z", 1, 0.0, "-", "force mode, arms: 1 presses along the taught tool axis sigma_R(theta*) e_z "
                                           "instead of force_dir"),
        Entry("force_ki", 1, FORCE_KI, "1/s", "force mode: integral gain on the force error (0: none)"),
        Entry("approach_speed", 1, 0.02, "m/s", "force mode: the largest deviation speed towards the surface"),
        Entry("max_deviation", 1, 0.02, "m", "force mode: the largest deviation beyond the taught path along n_f"),
        Entry("f_max", 1, F_MAX, "N", "force mode: FORCE_LIMIT (a fault, the safe output) above this force"),
        Entry("f_contact", 1, F_CONTACT, "N", "force mode: in contact after the force has been at least this for t_lost"),
        Entry("t_lost", 1, T_LOST, "s", "force mode: contact after this long at least f_contact; CONTACT_LOST after "
                                        "this long below it"),
        Entry(PROFILE_FLAG, 1, 0.0, "-", "force mode: 1 takes the set force from f_profile at theta* instead of f_d"),
        Entry(PROFILE_TABLE, PROFILE_COEF * nseg_max, 0.0, "N",
              "force mode: the set force's spline along theta, per path segment s the coefficients of "
              "(theta - theta_s)^j at [5 s + j] (from the Controller's f_profile, one value per path point)"),
    ]


def state_entries(Entry) -> list:
    """x's force-mode states (zero in the other modes)."""
    return [
        Entry("z_f", 1, 0.0, "N s", "force mode: integral of the force error f_d - f_n while in contact"),
        Entry("t_low", 1, 0.0, "s", "force mode: time the force has been below f_contact since the contact"),
        Entry("contact", 1, 0.0, "-", "force mode: 1 once the force has been at least f_contact for t_lost"),
        Entry("t_high", 1, 0.0, "s", "force mode: time the force has been at least f_contact before the contact"),
    ]


def diag_entries(Entry) -> list:
    return [
        Entry("f_n", 1, unit="N", doc="measured contact force along the force direction n_f (pressing: positive)"),
        Entry("f_n_ref", 1, unit="N", doc="its set point f_d (force mode; 0 in the other modes)"),
        Entry("xi_f", 1, unit="m", doc="transversal coordinate along the force direction n_f (c xi1 + s xi3)"),
        Entry("xi_o", 1, unit="m", doc="transversal coordinate along the other normal direction n_o (-s xi1 + c xi3)"),
    ]


STATUS_BITS = {
    "FORCE_LIMIT": (10, True, "force mode: the contact force along n_f exceeds f_max"),
    "CONTACT_LOST": (11, False, "force mode: the force stayed below f_contact for t_lost while in contact "
                                "(the deviation along n_f is held)"),
}
