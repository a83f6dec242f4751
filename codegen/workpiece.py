"""Workpieces of the simulated plants that the controller does not know: a plane, a cylinder (a
pipe) or a sphere, displaced and tilted against the taught path, that may end, for the DELTA's
ball and an arm's disc.

Every shape is given by the point where it is taught to touch (`plane_point`, on its surface)
and its outward normal there (`plane_normal`); a cylinder's axis (direction `axis`) and a
sphere's centre lie `radius` behind that point along the normal. A point x is in contact where
its signed distance s(x) from the surface (positive outside) is negative; the force acts along
the surface's outward normal at x:
  plane     s = n^T (x - p),                      n
  cylinder  s = |r - (r^T a) a| - radius,         (r - (r^T a) a) / |...|,   r = x - (p - radius n)
  sphere    s = |r| - radius,                     r / |r|
The material ends where (x - plane_point)^T extent_dir > extent (extent_dir: a direction in the
surface, normalised here), so a tool moving past that edge loses the contact. A soft shell
(stiffness k, damping d) and a smoothed Coulomb friction as in codegen/contact.py.
"""
from __future__ import annotations

import casadi as ca

from .layout import Entry

NO_END = 1e3  # m: the default extent, no edge within reach
SHAPES = {"notch": 0.0, "plane": 1.0, "cylinder": 2.0, "sphere": 3.0}  # the p_contact entry `shape`
CENTRE_EPS = 1e-9  # m: smoothing of |r| at a cylinder's axis or a sphere's centre (never 0/0)

PLANE_ENTRIES = [  # appended to the DELTA's p_contact (codegen/contact.py)
    Entry("shape", 1, SHAPES["notch"], "-", "0: the ball notch; 1: a plane; 2: a cylinder; 3: a sphere "
          "(plane_point, plane_normal, radius, axis, extent)"),
    Entry("plane_point", 3, (0.0, 0.0, 0.0), "m", "the point where the workpiece is taught to touch (on its surface, world)"),
    Entry("plane_normal", 3, (0.0, 0.0, 1.0), "-", "the workpiece's outward normal there (normalised here)"),
]
EXTENT_ENTRIES = [  # appended to the DELTA's and the arms' p_contact
    Entry("extent_dir", 3, (1.0, 0.0, 0.0), "-", "direction in the workpiece's surface along which it ends"),
    Entry("extent", 1, NO_END, "m", "the workpiece's material ends this far from its point along extent_dir"),
]
CURVED_ENTRIES = [  # appended after EXTENT_ENTRIES (the DELTA; the arms after their shape entry)
    Entry("radius", 1, 0.05, "m", "radius of a cylinder or a sphere (its axis or centre radius behind the point)"),
    Entry("axis", 3, (1.0, 0.0, 0.0), "-", "direction of a cylinder's axis (normal to plane_normal; normalised here)"),
]
ARM_SHAPE_ENTRY = Entry("shape", 1, SHAPES["plane"], "-", "1: a plate (plane); 2: a cylinder; 3: a sphere "
                        "(plate_point, plate_normal, radius, axis)")


def in_extent(x, point, extent_dir, extent):
    """1 where the surface point x is inside the workpiece's extent."""
    return ca.dot(x - point, extent_dir / ca.norm_2(extent_dir)) <= extent


def curved_surface(x, shape, point, n, radius, axis):
    """(depth, normal) of x below a cylinder's (shape 2) or a sphere's (else) surface: depth =
    radius - |r| (positive inside), the outward unit normal r / |r| at x."""
    r = x - (point - radius * n)
    a = axis / ca.norm_2(axis)
    r = ca.if_else(shape < 2.5, r - ca.dot(r, a) * a, r)  # the cylinder: from its axis
    dist = ca.sqrt(ca.sumsqr(r) + CENTRE_EPS ** 2)
    return radius - dist, r / dist


def select_surface(shape, plane, curved):
    """The plane's (depth, normal) where shape is a plane (exactly its own expressions), else the
    curved shape's."""
    is_curved = shape > 1.5
    return ca.if_else(is_curved, curved[0], plane[0]), ca.if_else(is_curved, curved[1], plane[1])


def ball_plane_force(y, dy, r_ball, point, normal, extent_dir, extent, k, d, mu, v_eps, shape=None, radius=None,
                     axis=None):
    """Force of the workpiece on a ball of radius r_ball centred at y (world): along the surface's
    normal where the ball penetrates (never pulls) and inside the extent, with smoothed Coulomb
    friction. shape (1 plane, 2 cylinder, 3 sphere) with radius, axis; None: the plane."""
    n = normal / ca.norm_2(normal)
    delta = r_ball - ca.dot(n, y - point)  # penetration of the ball's shell
    if shape is not None:
        depth, n_c = curved_surface(y, shape, point, n, radius, axis)
        delta, n = select_surface(shape, (delta, n), (r_ball + depth, n_c))
    v_n = ca.dot(n, dy)
    touch = ca.logic_and(delta > 0, in_extent(y - r_ball * n, point, extent_dir, extent))
    f_n = ca.if_else(touch, ca.fmax(0.0, k * delta - d * v_n), 0.0)
    v_t = dy - v_n * n
    return f_n * n - mu * f_n * v_t / ca.sqrt(ca.sumsqr(v_t) + v_eps ** 2)
