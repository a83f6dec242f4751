"""Tangential and transversal coordinates (13), (16)-(20) and the matrix E of (25)."""
from __future__ import annotations

import casadi as ca

from .frame import e_par_of, e_perp2_of
from .projection import alpha_beta
from .spline_path import segment_sigma


def path_coordinates(y_t, c, theta_s, theta_star, e_perp):
    """Everything that depends on the output position and the frame at theta*.

    Returns a dict with sigma, e_par, e_perp2, alpha, beta, xi1 (17), xi3 (18) and
    E = [beta e_par^T; e_perp^T; e_perp2^T] (25).
    """
    sigma = segment_sigma(c, theta_s, theta_star)
    e_par = e_par_of(c, theta_s, theta_star)
    e_perp2 = e_perp2_of(e_par, e_perp)  # (8)
    alpha, beta = alpha_beta(y_t, c, theta_s, theta_star)
    d = y_t - sigma
    E = ca.vertcat(beta * e_par.T, e_perp.T, e_perp2.T)  # (25)
    return {
        "sigma": sigma, "e_par": e_par, "e_perp2": e_perp2, "alpha": alpha, "beta": beta,
        "xi1": ca.dot(e_perp, d),  # (17)
        "xi3": ca.dot(e_perp2, d),  # (18), second normal (NOTES.md)
        "E": E,
    }


def projected_forces(E_coords, e_perp, f_y):
    """(34): [tau_par, tau_perp, tau_perp2] = E^-T tau_y, rows (1/beta) e_par^T, e_perp^T, e_perp2^T."""
    return ca.vertcat(ca.dot(E_coords["e_par"], f_y) / E_coords["beta"],
                      ca.dot(e_perp, f_y), ca.dot(E_coords["e_perp2"], f_y))
