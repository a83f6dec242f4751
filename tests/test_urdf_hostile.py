"""A URDF from anywhere (codegen/robots/urdf_checks.py): entities and external references never
resolved, absurd inertial data, bad axes, loops, duplicate or missing names, mesh-only links and
large files. Each case: a one-line URDFError that names the element, or the documented
acceptance with the model unchanged; the CLI's generate and the MuJoCo plant refuse a DTD too."""
from __future__ import annotations

import subprocess
import sys
import time

import casadi as ca
import numpy as np
import pytest

from pfcgen.codegen.robots.urdf_arm import URDFError, arm_model
from pfcgen.codegen.robots.urdf_checks import MAX_URDF_BYTES
from test_arm_dynamics import serial_urdf  # the synthetic 6-joint arm base_link -> link1..6 -> flange

SECRET = "pfcgen-secret-7f3a"  # the content of a file an entity or a mesh points to


def hostile(tmp_path, edit=None, prolog="", extra=""):
    """The synthetic arm's URDF with `prolog` before <robot> and `edit` (old, new) applied."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = serial_urdf(tmp_path, extra=extra)
    text = path.read_text()
    if edit is not None:
        assert edit[0] in text, edit[0]
        text = text.replace(edit[0], edit[1], 1)
    path.write_text(prolog + text)
    return path


def refused(path, pattern):
    with pytest.raises(URDFError, match=pattern) as info:
        arm_model(path, "flange")
    msg = str(info.value)
    assert "\n" not in msg and SECRET not in msg
    return msg


@pytest.fixture
def secret(tmp_path):
    f = tmp_path / "secret.txt"
    f.write_text(SECRET)
    return f


# -- entities, DTDs: never resolved -------------------------------------------------------------

def test_external_entity_is_refused_and_its_file_never_read(tmp_path, secret):
    prolog = f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY leak SYSTEM "file://{secret}">]>\n'
    path = hostile(tmp_path, ('name="link1"', 'name="link1&leak;"'), prolog)
    refused(path, r"arm\.urdf has a <!DOCTYPE> \(DTDForbidden\): a URDF needs no DTD")


def test_external_dtd_and_parameter_entity_are_refused(tmp_path, secret):
    for prolog in (f'<!DOCTYPE robot SYSTEM "file://{secret}">\n',
                   f'<!DOCTYPE robot [<!ENTITY % p SYSTEM "file://{secret}"> %p;]>\n'):
        refused(hostile(tmp_path, prolog=prolog), r"has a <!DOCTYPE>")


def test_entity_expansion_bomb_is_refused_at_once(tmp_path):
    """The billion laughs: ten levels of ten references (10^10 'lol's if expanded)."""
    ents = '<!ENTITY l0 "lol">' + "".join(f'<!ENTITY l{i} "{f"&l{i - 1};" * 10}">' for i in range(1, 11))
    path = hostile(tmp_path, ('name="link1"', 'name="&l10;"'), f"<!DOCTYPE robot [{ents}]>\n")
    t0 = time.perf_counter()
    refused(path, r"has a <!DOCTYPE>")
    assert time.perf_counter() - t0 < 5.0  # no expansion: refused before any entity is looked at


def test_internal_entity_is_refused_too(tmp_path):
    """Even a harmless internal entity: no DTD at all (one rule, nothing expanded)."""
    path = hostile(tmp_path, ('name="link1"', 'name="&n;"'), '<!DOCTYPE robot [<!ENTITY n "link1">]>\n')
    refused(path, r"DTDForbidden")


def test_cli_generate_refuses_a_dtd_in_one_line_and_writes_nothing(tmp_path, secret):
    prolog = f'<!DOCTYPE robot [<!ENTITY leak SYSTEM "file://{secret}">]>\n'
    path = hostile(tmp_path, ('name="link1"', 'name="link1&leak;"'), prolog)
    out = tmp_path / "gen"
    p = subprocess.run([sys.executable, "-m", "pfcgen.runtime.tools.cli", "generate", "--robot", str(path),
                        "--tool", "flange", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "<!DOCTYPE>" in lines[0] and "Traceback" not in p.stderr, p.stderr
    assert SECRET not in p.stderr + p.stdout
    assert not out.exists() or not any(out.rglob("*"))


def test_mujoco_plant_refuses_a_dtd(tmp_path, secret):
    from pfcgen.runtime.sim.mujoco_plant import MujocoPlantError, dynamics_urdf

    prolog = f'<!DOCTYPE robot [<!ENTITY leak SYSTEM "file://{secret}">]>\n'
    path = hostile(tmp_path, ('name="link1"', 'name="link1&leak;"'), prolog)
    with pytest.raises(MujocoPlantError, match=r"has a <!DOCTYPE> \(DTDForbidden\)") as info:
        dynamics_urdf(path, [f"j{i}" for i in range(1, 7)], "flange")
    assert SECRET not in str(info.value)


# -- inertial data --------------------------------------------------------------------------

MASS = '<mass value="1.4"/>'  # link1's
INERTIA = '<inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.03" iyz="0.002" izz="0.02"/>'


@pytest.mark.parametrize("value,pattern", [
    ("-1", r"link 'link1' <inertial> has a negative mass -1"),
    ("nan", r"link 'link1' <inertial> <mass value> is 'nan', not 1 finite number"),
    ("inf", r"<mass value> is 'inf', not 1 finite"),
    ("1e400", r"<mass value> is '1e400', not 1 finite"),
    ("heavy", r"<mass value> is 'heavy', not 1 finite"),
])
def test_bad_mass(tmp_path, value, pattern):
    refused(hostile(tmp_path, (MASS, f'<mass value="{value}"/>')), pattern)


def test_missing_mass(tmp_path):
    refused(hostile(tmp_path, (MASS, "")), r"link 'link1' <inertial> has no <mass value=...>")


@pytest.mark.parametrize("inertia,pattern", [
    ('ixx="nan" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.01"', r"link 'link1' <inertial> <inertia ixx> is 'nan'"),
    ('ixx="0.02" ixy="0" ixz="0" iyy="-inf" iyz="0" izz="0.01"', r"<inertia iyy> is '-inf', not 1 finite"),
    ('ixx="-0.02" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.01"', r"link 'link1' <inertial> has an inertia that is "
     r"not positive semi-definite \(principal moments -0\.02, 0\.01, 0\.03\)"),
    ('ixx="0.01" ixy="0.02" ixz="0" iyy="0.01" iyz="0" izz="0.01"', r"not positive semi-definite"),
    ('ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.01"', r"link 'link1' <inertial> has principal moments "
     r"0\.001, 0\.001, 0\.01 that violate the triangle inequality"),
])
def test_bad_inertia(tmp_path, inertia, pattern):
    refused(hostile(tmp_path, (INERTIA, f"<inertia {inertia}/>")), pattern)


def test_placeholder_inertia_of_a_link_the_model_does_not_move_is_accepted(tmp_path):
    """base_link does not move: a triangle-violating placeholder there (as in several published
    URDFs) is accepted and changes nothing; on link1 it is refused (test_bad_inertia)."""
    bad = ('<link name="base_link"><inertial><mass value="4"/><inertia ixx="0.001" ixy="0" ixz="0" '
           'iyy="0.001" iyz="0" izz="0.01"/></inertial></link>')
    a = arm_model(hostile(tmp_path / "a", ('<link name="base_link"/>', bad)), "flange")
    b = arm_model(hostile(tmp_path / "b"), "flange")
    assert_same_model(a, b)


def test_massless_link_is_accepted(tmp_path):
    zero = '<mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>'
    s = arm_model(hostile(tmp_path, (MASS + INERTIA, zero)), "flange")
    assert np.all(np.isfinite(_numbers(s, s.nominal_q)))


# -- joints: axes, origins, limits ----------------------------------------------------------

AXIS1 = '<axis xyz="0 0 1"/>'  # j1's


@pytest.mark.parametrize("axis,pattern", [
    ("0 0 0", r"joint 'j1' has a zero <axis xyz>"),
    ("0 0 2", r"joint 'j1' has an <axis xyz> of length 2, not 1 \(within 0\.001\): write the unit vector"),
    ("0 0 nan", r"joint 'j1' <axis xyz> is '0 0 nan', not 3 finite number"),
    ("0 1", r"joint 'j1' <axis xyz> is '0 1', not 3 finite number"),
])
def test_bad_axis(tmp_path, axis, pattern):
    refused(hostile(tmp_path, (AXIS1, f'<axis xyz="{axis}"/>')), pattern)


def test_nearly_unit_axis_is_normalised(tmp_path):
    """An axis within 1e-3 of unit length is the unit vector: the model of the exact one."""
    a = arm_model(hostile(tmp_path / "a", (AXIS1, '<axis xyz="0 0 1.0005"/>')), "flange")
    b = arm_model(hostile(tmp_path / "b"), "flange")
    assert_same_model(a, b)


@pytest.mark.parametrize("edit,pattern", [
    (('<origin xyz="0 0 0.1" rpy="0.1 0 0"/>', '<origin xyz="0 0 inf" rpy="0.1 0 0"/>'),
     r"joint 'j1' <origin xyz> is '0 0 inf', not 3 finite"),
    (('<limit lower="-2.5"', '<limit lower="-inf"'), r"joint 'j1' <limit lower> is '-inf', not 1 finite"),
    (('effort="50"', 'effort="nan"'), r"joint 'j1' <limit effort> is 'nan'"),
])
def test_non_finite_joint_data(tmp_path, edit, pattern):
    refused(hostile(tmp_path, edit), pattern)


# -- structure: names, links, loops -----------------------------------------------------------

def test_duplicate_link_name(tmp_path):
    refused(hostile(tmp_path, extra='<link name="link3"/>'), r"link name\(s\) 'link3' used more than once")


def test_duplicate_joint_name(tmp_path):
    extra = '<link name="cam"/><joint name="j2" type="fixed"><parent link="link2"/><child link="cam"/></joint>'
    refused(hostile(tmp_path, extra=extra), r"joint name\(s\) 'j2' used more than once")


def test_missing_link(tmp_path):
    extra = '<joint name="cam_joint" type="fixed"><parent link="link2"/><child link="camera"/></joint>'
    refused(hostile(tmp_path, extra=extra),
            r"joint 'cam_joint' has child link 'camera', which is not a <link> of the file")


def test_link_without_a_name(tmp_path):
    refused(hostile(tmp_path, extra="<link/>"), r"a <link> without a name")


def test_link_moved_by_two_joints_is_a_closed_chain(tmp_path):
    extra = '<joint name="back" type="fixed"><parent link="link5"/><child link="link2"/></joint>'
    refused(hostile(tmp_path, extra=extra), r"link 'link2' is the child of joints 'j2' and 'back' \(a closed chain")


def test_loop_off_the_chain(tmp_path):
    """Two links that move each other, not connected to the arm: a loop no walk from the tool sees."""
    extra = ('<link name="a"/><link name="b"/><joint name="ab" type="fixed"><parent link="a"/><child link="b"/>'
             '</joint><joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>')
    refused(hostile(tmp_path, extra=extra), r"the joints form a loop through link '[ab]'")


def test_joint_with_the_same_parent_and_child(tmp_path):
    extra = '<joint name="self" type="fixed"><parent link="link3"/><child link="link3"/></joint>'
    refused(hostile(tmp_path, extra=extra), r"joint 'self' has link 'link3' as both parent and child")


# -- meshes and size: documented acceptances ------------------------------------------------------

def test_mesh_only_link_is_massless_and_its_mesh_never_opened(tmp_path, secret):
    """A link with only a visual and a collision mesh (no <inertial>) on the chain: massless (the
    URDF default); the mesh file, here a secret text, is never opened: the same model as without."""
    mesh = (f'<link name="flange"><visual><geometry><mesh filename="file://{secret}"/></geometry></visual>'
            f'<collision><geometry><mesh filename="{secret}" scale="1 1 1"/></geometry></collision></link>')
    a = arm_model(hostile(tmp_path / "a", ('<link name="flange"/>', mesh)), "flange")
    b = arm_model(hostile(tmp_path / "b"), "flange")
    assert_same_model(a, b)


def test_a_file_of_several_megabytes_is_read(tmp_path):
    """6 MB: the arm and 40,000 fixed marker links hanging off base_link (which does not move),
    each with a visual mesh: read and checked in a few seconds, the arm's model unchanged."""
    n = 40_000
    extra = "".join(f'<link name="m{i}"><visual><geometry><mesh filename="m{i}.stl"/></geometry></visual></link>'
                    f'<joint name="mj{i}" type="fixed"><parent link="base_link"/><child link="m{i}"/>'
                    f'<origin xyz="{i * 1e-4} 0 0"/></joint>' for i in range(n))
    path = hostile(tmp_path / "a", extra=extra)
    assert path.stat().st_size > 6e6
    t0 = time.perf_counter()
    from pfcgen.codegen.robots.urdf_checks import read
    read(path)
    assert time.perf_counter() - t0 < 30.0


def test_a_file_beyond_the_size_limit_is_refused_unread(tmp_path):
    path = hostile(tmp_path)
    with path.open("a") as f:
        f.write("<!--" + " " * MAX_URDF_BYTES + "-->")
    refused(path, rf"arm\.urdf has {path.stat().st_size} bytes, more than the {MAX_URDF_BYTES} a URDF may have")


# -- helpers ------------------------------------------------------------------------------------

def _numbers(spec, q):
    m = spec.model
    f = ca.Function("f", [m.q, m.dq, m.params], m.resolve([m.h, m.J, m.D, m.n]))
    p = np.array(spec.params.nominal())
    return np.concatenate([np.array(o).ravel() for o in f(q, 0.1 * np.ones(6), p)])


def assert_same_model(a, b):
    """The two specs give the same h, J, D, n (bit for bit: one run, the same arithmetic)."""
    assert [j["name"] for j in a.joints] == [j["name"] for j in b.joints]
    np.testing.assert_array_equal(a.nominal_q, b.nominal_q)
    for q in (a.nominal_q, a.nominal_q + 0.3):
        np.testing.assert_array_equal(_numbers(a, q), _numbers(b, q))
