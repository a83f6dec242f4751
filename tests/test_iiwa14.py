"""The bundled KUKA LBR iiwa 14 (codegen/robots/iiwa14.py): the shipped URDF is the module's output,
and it is the modified DH table (with the base height and the flange), the identified inertial
and friction parameters and the data sheet's limits. No build: numpy, Pinocchio and CasADi only
(the generated library is checked in tests/test_redundant.py with the Panda's checks)."""
from __future__ import annotations

import math

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from pfcgen.codegen.robots import get_robot, iiwa14
from pfcgen.codegen.robots.urdf_arm import HADAMARD_NOMINAL, hadamard_ratio

TOL = 1e-10
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def pin_iiwa():
    model = pin.buildModelFromUrdf(str(iiwa14.URDF_PATH))
    return model, model.createData(), model.getFrameId(iiwa14.TOOL)


def _T(R=np.eye(3), p=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def mdh_frames(q):
    """World <- link i (i = 1..7) by the table: Tz(base) Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(q_i) Tz(d_i)."""
    T, out = _T(p=(0.0, 0.0, iiwa14.BASE_HEIGHT)), []
    for i in range(7):
        T = T @ _T(_rx(iiwa14.ALPHA[i])) @ _T(p=(iiwa14.A[i], 0, 0)) @ _T(_rz(q[i])) @ _T(p=(0, 0, iiwa14.D[i]))
        out.append(T)
    return out


def _random_q(n, seed):
    rng = np.random.default_rng(seed)
    r = np.radians(iiwa14.RANGE_DEG)
    return [rng.uniform(-r, r) for _ in range(n)]


def test_shipped_urdf_is_the_modules_output():
    assert iiwa14.URDF_PATH.read_text() == iiwa14.urdf_text(), \
        "data/iiwa14.urdf is stale: python -m pfcgen.codegen.robots.iiwa14 --write"


def test_urdf_is_the_mdh_table_with_base_and_flange(pin_iiwa):
    model, data, frame = pin_iiwa
    pin.framesForwardKinematics(model, data, np.zeros(7))
    np.testing.assert_allclose(data.oMf[frame].translation, (0, 0, 0.36 + 0.42 + 0.4 + 0.126), atol=1e-15)
    for q in _random_q(10, 1):
        pin.framesForwardKinematics(model, data, q)
        T7 = mdh_frames(q)[-1]
        flange = T7 @ _T(p=(0, 0, iiwa14.FLANGE))
        assert np.max(np.abs(data.oMf[frame].homogeneous - flange)) < TOL


def test_inertias_are_the_identified_ones_made_physical():
    """Only links 4 and 7 are corrected, by the smallest isotropic 1e-5 step, and every link's
    principal moments then meet the triangle inequality."""
    for i, row in enumerate(iiwa14.INERTIA):
        I0 = iiwa14.inertia_tensor(row)
        I = iiwa14.physical_inertia(I0)
        c = I[0, 0] - I0[0, 0]
        np.testing.assert_allclose(I - I0, c * np.eye(3), atol=1e-15)
        ev0, ev = np.linalg.eigvalsh(I0), np.linalg.eigvalsh(I)
        assert ev[2] <= ev[0] + ev[1] + 1e-15
        if i + 1 in (4, 7):
            assert ev0[2] > ev0[0] + ev0[1] and 0 < c <= 7e-5 + 1e-15 and ev[2] > ev[0] + ev[1] - iiwa14.INERTIA_STEP
        else:
            assert c == 0.0


def test_mass_matrix_and_gravity_are_the_tables(pin_iiwa):
    """Pinocchio's M(q) and g(q) of the URDF equal those of the table's rigid bodies in numpy:
    M = sum m_i Jv_i^T Jv_i + Jw_i^T R_i I_i R_i^T Jw_i at each link's centre of mass."""
    model, data, _ = pin_iiwa
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    for q in _random_q(6, 2):
        frames = mdh_frames(q)
        M, g = np.zeros((7, 7)), np.zeros(7)
        for i, T in enumerate(frames):
            c = T[:3, :3] @ np.array(iiwa14.COM[i]) + T[:3, 3]
            Jv, Jw = np.zeros((3, 7)), np.zeros((3, 7))
            for j in range(i + 1):
                z, o = frames[j][:3, 2], frames[j][:3, 3]
                Jw[:, j], Jv[:, j] = z, np.cross(z, c - o)
            I = T[:3, :3] @ iiwa14.physical_inertia(iiwa14.inertia_tensor(iiwa14.INERTIA[i])) @ T[:3, :3].T
            M += iiwa14.MASS[i] * Jv.T @ Jv + Jw.T @ I @ Jw
            g += Jv.T @ np.array([0.0, 0.0, 9.81 * iiwa14.MASS[i]])
        Mp = pin.crba(model, data, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        assert np.max(np.abs(M - Mp)) < TOL
        assert np.max(np.abs(g - pin.computeGeneralizedGravity(model, data, q))) < TOL


def test_bundled_iiwa14_has_the_data_sheets_limits_and_the_identified_friction():
    spec = get_robot("iiwa14")
    assert spec.name == "iiwa14" and spec.info["tool"] == "iiwa14_flange"
    assert spec.info["redundancy"]["spec"] == "joint:iiwa14_joint_3"
    joints = spec.info["joints"]
    assert [j["name"] for j in joints] == list(iiwa14.JOINTS)
    np.testing.assert_allclose([j["upper"] for j in joints], np.radians([170, 120, 170, 120, 170, 120, 175]))
    np.testing.assert_allclose([j["lower"] for j in joints], -np.radians([170, 120, 170, 120, 170, 120, 175]))
    assert [j["effort"] for j in joints] == [320, 320, 176, 176, 110, 40, 40]
    np.testing.assert_allclose([j["velocity"] for j in joints], np.radians([85, 85, 100, 75, 130, 135, 135]))
    lay, p = spec.params, np.array(spec.params.nominal())
    np.testing.assert_array_equal(p[lay.slice("d_visc")], iiwa14.FV)
    np.testing.assert_array_equal(p[lay.slice("f_coulomb")], iiwa14.FC)
    np.testing.assert_array_equal(spec.nominal_q, iiwa14.NOMINAL_Q)


def test_nominal_pose_is_regular_with_the_flange_down(pin_iiwa):
    model, data, frame = pin_iiwa
    q = np.array(iiwa14.NOMINAL_Q)
    pin.framesForwardKinematics(model, data, q)
    np.testing.assert_allclose(data.oMf[frame].rotation[:, 2], (0, 0, -1), atol=1e-12)
    J = np.vstack([pin.computeFrameJacobian(model, data, q, frame, LWA), np.eye(7)[[2]]])
    assert hadamard_ratio(J) > 10 * HADAMARD_NOMINAL


def test_joint_limit_status_of_the_generated_step():
    """JOINT_LIMIT in the iiwa's step, evaluated by CasADi (no build): clear at the nominal pose
    (45 degrees from the nearest limit, joints 4 and 6) with the default margin of 5 degrees and
    with a margin just below 45 degrees, set just above it and with joint 4 moved within 5 degrees
    of its limit; a warning: the output is the law's in every case."""
    from scipy.spatial.transform import Rotation

    from pfcgen.codegen import step
    from pfcgen.codegen.layout import status_bits
    from pfcgen.runtime.path import Path

    spec = get_robot("iiwa14")
    lay = spec.layouts
    bits = lay.status_bits()
    assert bits["JOINT_LIMIT"] == (12, False, bits["JOINT_LIMIT"][2]) and "JOINT_LIMIT" not in status_bits()
    f = step.step_function(spec.model, spec.nominal_q, spec.params.nominal(), prefix="iiwa14_")
    model = pin.buildModelFromUrdf(str(iiwa14.URDF_PATH))
    data, frame = model.createData(), model.getFrameId(iiwa14.TOOL)
    q0 = np.array(iiwa14.NOMINAL_Q)
    pin.framesForwardKinematics(model, data, q0)
    y0, R0 = data.oMf[frame].translation, data.oMf[frame].rotation
    s = np.linspace(-0.05, 0.05, 5)
    path = Path.from_poses(y0 + np.outer(s, (1.0, 0.0, 0.0)), [Rotation.from_matrix(R0).as_quat()] * 5)
    P, X, D = lay.ctrl, lay.state, lay.diag
    x = np.zeros(X.size)
    x[X.index("theta_star")], x[X.slice("e_perp")] = 0.5 * (path.theta_0 + path.theta_end), (0.0, 0.0, 1.0)
    ins = {"q": q0, "dq": np.zeros(7), "f_meas": np.zeros(6), "x": x, "ref": np.zeros(lay.ref.size),
           "p_robot": spec.params.nominal(), **path.table()}
    d_min = np.radians(45.0)

    def run(margin=None, q=None):
        p = np.array(P.nominal())
        if margin is not None:
            p[P.index("joint_limit_margin")] = margin
        args = {**ins, "p_ctrl": p, **({"q": q} if q is not None else {})}
        tau, _, diag = (np.array(o).ravel() for o in f.call([args[n] for n in f.name_in()]))
        status = int(diag[D.index("status")])
        if q is None:  # on the path: no fault, the law's output
            assert not status & sum(1 << b for b, fault, _ in bits.values() if fault), status
        return tau, bool(status >> 12 & 1)

    tau0, near = run()
    assert not near and P.nominal()[P.index("joint_limit_margin")] == pytest.approx(np.radians(5.0))
    tau1, near = run(d_min - 1e-3)
    assert not near
    tau2, near = run(d_min + 1e-3)
    assert near and np.array_equal(tau1, tau2)  # a warning: the same output
    q = q0.copy()
    q[3] = -np.radians(120.0 - 4.0)  # off the path (a fault may be raised as well): the bit regardless
    assert run(q=q)[1] and not run(0.0, q=q)[1]
