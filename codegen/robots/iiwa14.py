"""The bundled KUKA LBR iiwa 14 R820 (`--robot iiwa14`): its URDF, written by pfcgen from numbers.

The numbers (facts; ../shared/REDUNDANCY.md):
- kinematics: the modified DH table (Craig) of the public peer implementation, alpha_{i-1}, a_{i-1},
  d_i, offsets 0, plus what the peer leaves out: the base height (joint 2's axis 0.36 m above the
  base) and the 0.126 m flange, a fixed tool frame beyond joint 7 along its axis;
- inertial: the identified masses, centres of mass and inertias about them per link in its own
  frame (Stuerz, Affolter, Smith, IFAC 2017, as the peer carries them);
- friction: the identified viscous Fv and Coulomb Fc per joint, written as <dynamics damping
  friction>, and the arm's p_robot defaults d_visc, f_coulomb (urdf_arm reads them for this arm);
- limits: the data sheet's joint ranges, maximum torques (<limit effort>) and speeds (<limit velocity>).

The MDH transform Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(q_i) Tz(d_i) is a URDF joint with origin
xyz = (a_{i-1}, -d_i sin alpha_{i-1}, d_i cos alpha_{i-1}), rpy = (alpha_{i-1}, 0, 0), axis z
(Tz commutes with Rz); joint 1's origin is raised by the base height.

The identified inertias of links 4 and 7 violate the triangle inequality (the largest principal
moment exceeds the sum of the others by 6.8e-5 and 5.1e-5 kg m^2), which urdf_checks refuses: each
link gets the smallest isotropic c I that restores it (c = the excess rounded up to 1e-5 kg m^2,
mass and centre of mass unchanged; physical_inertia).

The shipped file data/iiwa14.urdf is this module's output:
`python -m pfcgen.codegen.robots.iiwa14 --write` writes it, tests/test_iiwa14.py checks they agree.
"""
from __future__ import annotations

import argparse
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

NAME = "iiwa14"
URDF_PATH = Path(__file__).resolve().parent / "data" / f"{NAME}.urdf"
TOOL = f"{NAME}_flange"
JOINTS = tuple(f"{NAME}_joint_{i}" for i in range(1, 8))
REDUNDANCY = f"joint:{JOINTS[2]}"  # the peer's extra output: joint 3
# nominal pose: q_1 = -90 deg, q_2 = 30 deg, the elbow q_4 = -75 deg, q_6 = 75 deg, the others 0: the
# arm reaches along +y, the flange points down at (0, 0.596, 0.494) m, the Hadamard ratio of J_hat
# (with the row of q_3) is 0.19. The free-space experiment's path (the tool turning 100 deg about a
# chord along y) then keeps J_hat's ratio above 0.08 and the joints 16 deg inside their limits (its
# poses solved for q with q_3 = 0); reaching along x instead (q_1 = 0), that turn is in the arm's
# plane and takes q_6 through 0 (the wrist singularity).
NOMINAL_Q = (-math.pi / 2, math.pi / 6, 0.0, -5 * math.pi / 12, 0.0, 5 * math.pi / 12, 0.0)

BASE_HEIGHT = 0.36  # m, base to joint 2's axis
FLANGE = 0.126  # m, joint 7's frame to the flange along its axis
# modified DH (Craig): alpha_{i-1} (rad), a_{i-1} (m), d_i (m), offsets 0
ALPHA = (0.0, math.pi / 2, -math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2)
A = (0.0,) * 7
D = (0.0, 0.0, 0.42, 0.0, 0.4, 0.0, 0.0)
MASS = (3.94781, 4.50275, 2.45520, 2.61155, 3.41000, 3.38795, 0.35432)  # kg
COM = ((-0.00351, 0.00160, -0.03139), (-0.00767, 0.16669, -0.00355), (-0.00225, -0.03492, -0.02652),
       (0.00020, -0.05268, 0.03818), (0.00005, -0.00237, -0.21134), (0.00049, 0.02019, -0.02750),
       (-0.03466, -0.02324, 0.07138))  # m, in each link's frame
# about the centre of mass, link frame axes: Ixx, Iyy, Izz, Ixy, Iyz, Izx (kg m^2)
INERTIA = ((0.00455, 0.00454, 0.00029, 0.0, 0.0, 0.0), (0.00032, 0.00010, 0.00042, 0.0, 0.0, 0.0),
           (0.00223, 0.00219, 0.00073, -0.00005, 0.00007, 0.00007),
           (0.03844, 0.01144, 0.04988, 0.00088, -0.00112, -0.00011),
           (0.00277, 0.00284, 0.00012, -0.00001, 0.00001, 0.00001),
           (0.00050, 0.00281, 0.00232, -0.00005, -0.00003, -0.00004),
           (0.00795, 0.01089, 0.00294, -0.00022, -0.00029, -0.00029))
FV = (0.24150, 0.37328, 0.11025, 0.10000, 0.10000, 0.12484, 0.10000)  # N m s/rad
FC = (0.31909, 0.18130, 0.07302, 0.17671, 0.03463, 0.13391, 0.08710)  # N m
# LBR iiwa 14 R820 data sheet
RANGE_DEG = (170, 120, 170, 120, 170, 120, 175)
TORQUE = (320, 320, 176, 176, 110, 40, 40)  # N m
SPEED_DEG = (85, 85, 100, 75, 130, 135, 135)  # deg/s
INERTIA_STEP = 1e-5  # kg m^2: the isotropic correction's rounding (physical_inertia)


def inertia_tensor(row) -> np.ndarray:
    xx, yy, zz, xy, yz, zx = row
    return np.array([[xx, xy, zx], [xy, yy, yz], [zx, yz, zz]])


def physical_inertia(I: np.ndarray) -> np.ndarray:
    """I + c 1 with the smallest c (a multiple of INERTIA_STEP, 0 if none is needed) for which the
    principal moments meet the triangle inequality (adding c to each moment lowers the excess
    l3 - l1 - l2 by c)."""
    ev = np.linalg.eigvalsh(I)
    excess = ev[2] - ev[0] - ev[1]
    c = 0.0 if excess <= 1e-12 else math.ceil(excess / INERTIA_STEP) * INERTIA_STEP
    return np.round(I + c * np.eye(3), 12)  # the sum's rounding off the written text


def _num(x: float) -> str:
    return repr(float(x) + 0.0)  # shortest round-trip text; -0.0 written as 0.0


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _link(root: ET.Element, i: int) -> None:
    link = ET.SubElement(root, "link", name=f"{NAME}_link_{i}")
    if i == 0:
        return  # the base: fixed to the world, no dynamics
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_vec(COM[i - 1]), rpy="0.0 0.0 0.0")
    ET.SubElement(inertial, "mass", value=_num(MASS[i - 1]))
    I = physical_inertia(inertia_tensor(INERTIA[i - 1]))
    ET.SubElement(inertial, "inertia", ixx=_num(I[0, 0]), ixy=_num(I[0, 1]), ixz=_num(I[0, 2]),
                  iyy=_num(I[1, 1]), iyz=_num(I[1, 2]), izz=_num(I[2, 2]))


def _joint(root: ET.Element, i: int) -> None:
    """Joint i (1..7): the MDH row i as a URDF joint (the module's docstring)."""
    al, a, d = ALPHA[i - 1], A[i - 1], D[i - 1]
    xyz = np.round((a, -d * math.sin(al), d * math.cos(al) + (BASE_HEIGHT if i == 1 else 0.0)), 12)  # cos(pi/2) off
    j = ET.SubElement(root, "joint", name=JOINTS[i - 1], type="revolute")
    ET.SubElement(j, "parent", link=f"{NAME}_link_{i - 1}")
    ET.SubElement(j, "child", link=f"{NAME}_link_{i}")
    ET.SubElement(j, "origin", xyz=_vec(xyz), rpy=_vec((al, 0.0, 0.0)))
    ET.SubElement(j, "axis", xyz="0.0 0.0 1.0")
    r = math.radians(RANGE_DEG[i - 1])
    ET.SubElement(j, "limit", lower=_num(-r), upper=_num(r), effort=_num(TORQUE[i - 1]),
                  velocity=_num(math.radians(SPEED_DEG[i - 1])))
    ET.SubElement(j, "dynamics", damping=_num(FV[i - 1]), friction=_num(FC[i - 1]))


def urdf_text() -> str:
    """The iiwa 14's URDF: base link 0, links 1-7 with their inertials, the flange (tool frame)."""
    root = ET.Element("robot", name=NAME)
    root.append(ET.Comment(" written by pfcgen (codegen/robots/iiwa14.py) from the modified DH table, the "
                           "identified inertial and friction parameters and the LBR iiwa 14 R820 data sheet "))
    for i in range(8):
        _link(root, i)
    ET.SubElement(root, "link", name=TOOL)
    for i in range(1, 8):
        _joint(root, i)
    flange = ET.SubElement(root, "joint", name=f"{NAME}_flange_joint", type="fixed")
    ET.SubElement(flange, "parent", link=f"{NAME}_link_7")
    ET.SubElement(flange, "child", link=TOOL)
    ET.SubElement(flange, "origin", xyz=_vec((0.0, 0.0, FLANGE)), rpy="0.0 0.0 0.0")
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="write the bundled iiwa 14's URDF from its numbers")
    ap.add_argument("--write", action="store_true", help=f"write it to {URDF_PATH} (else print it)")
    args = ap.parse_args(argv)
    if args.write:
        URDF_PATH.parent.mkdir(exist_ok=True)
        URDF_PATH.write_text(urdf_text())
        print(f"wrote {URDF_PATH}")
    else:
        print(urdf_text(), end="")


if __name__ == "__main__":
    main()
