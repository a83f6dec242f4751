"""The rotational subsystem for a tool rotation (m_r = 3): wrench sensor, (49)/(36) and (35d).

(21') and (22') live in feedback_law.py (rotational_output). Here:
- the force/torque sensor at the tool frame: it measures in its own axes and sees the tool's
  weight (payload mass m_p, centre of mass c_p in the sensor frame). The raw reading rotated
  into world axes is the whole external wrench on the flange, used by (30) as tau_ext; the
  payload's weight removed from it (as ros2_control's admittance controller does) is the
  contact wrench the impedance (35) sees;
- the rotational rows of the controllers, with zeta1^p = zeta1^d + w_r and w_r the state of
  the rotational impedance m_r w_r'' + d_r w_r' + k_r w_r = tau_r (35d), tau_r the rotational
  rows of the projected wrench J_hat^-T tau_ext (34). zeta1 is an error against sigma_R(theta*)
  in the path's frame, so k_r does not depend on the reference orientation.
"""
from __future__ import annotations

import casadi as ca

from .controller import inner_loop, position_control
from .impedance import impedance_accel, zoh_next


def sensor_wrench(R, f_meas, payload_mass, payload_com, g):
    """(raw, contact): the sensor's wrench [force; torque at the sensor origin] in world axes,
    and the same without the payload's weight."""
    f_raw, mu_raw = R @ f_meas[:3], R @ f_meas[3:6]
    weight = payload_mass * ca.vertcat(0, 0, -g)
    r_com = R @ payload_com
    return ca.vertcat(f_raw, mu_raw), ca.vertcat(f_raw - weight, mu_raw - ca.cross(r_com, weight))


def rotational_rows(zeta, dzeta, ref_pos, ref_vel, ref_acc, z_prev, w, dw, tau_r, P, Ts, compliant, inner_i):
    """v_r of (49) in position mode or (36) after (35d) in compliance mode, and what the next
    state needs: returns dict with v_r, zeta_p, z (integrated), ddw (impedance acceleration)."""
    m_r, d_r, k_r = P("m_r_d"), P("d_r_d"), P("k_r_d")
    a0, a1, a2 = (P("a_r")[i] for i in range(3))
    w = ca.if_else(compliant, w, ca.DM.zeros(w.numel()))
    dw = ca.if_else(compliant, dw, ca.DM.zeros(dw.numel()))
    ddw = ca.if_else(compliant, impedance_accel(w, dw, tau_r, m_r, d_r, k_r), ca.DM.zeros(w.numel()))
    zeta_p, dzeta_p, ddzeta_p = ref_pos + w, ref_vel + dw, ref_acc + ddw
    e, de = zeta - zeta_p, dzeta - dzeta_p
    z = z_prev + Ts * e
    v_pos = position_control(e, de, ddzeta_p, z, a0, a1, a2)  # (49), rotational rows
    v_comp = inner_loop(e, de, ddzeta_p, a1, a2) - ca.if_else(inner_i, a0 * z, ca.DM.zeros(z.numel()))  # (36)
    return {"v_r": ca.if_else(compliant, v_comp, v_pos), "zeta_p": zeta_p, "z": z, "w": w, "dw": dw}


def impedance_next(w, dw, tau_r, zoh, first):
    """(35d) over one period, exact for the sampled and held torque (impedance.impedance_zoh):
    channel i's Phi and Gamma are entries first + i of zoh (impedance.zoh_next)."""
    w_next, dw_next = [], []
    for i in range(w.numel()):
        s = zoh_next(zoh, first + i, w[i], dw[i], tau_r[i])
        w_next.append(s[0])
        dw_next.append(s[1])
    return ca.vertcat(*w_next), ca.vertcat(*dw_next)
