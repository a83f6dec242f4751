"""runtime/tools/peer_compare.py without the peer's checkout: the paths pfcgen is given for the
peer's "Random_smooth" scenario at the wrist centre and at the flange, and (where both iiwa14
robots are generated) the one start configuration they share."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pfcgen.codegen.robots import iiwa14
from pfcgen.runtime.errors import LibraryMissing, PathError
from pfcgen.runtime.library import generated_robots
from pfcgen.runtime.path import Path
from pfcgen.runtime.robot import ArmRobot
from pfcgen.runtime.tools.peer_compare import POINTS, peer_path, pfcgen_poses, start_configuration


def test_random_smooth_wrist_path_runs_flange_path_has_a_cusp():
    if not generated_robots():
        pytest.skip("a Path needs a generated robot's table size: run `pfcgen generate` first")
    pts, rots = peer_path("Random_smooth")
    wp, wr = pfcgen_poses(pts, rots, "wrist")
    fp, fr = pfcgen_poses(pts, rots, "flange")
    assert np.allclose(wp - pts, [0.0, 0.0, iiwa14.BASE_HEIGHT]) and np.allclose(np.linalg.norm(fp - wp, axis=1), 0.126)
    path = Path.from_poses(wp, Rotation.from_matrix(wr).as_quat())  # the wrist centre's: accepted
    assert path.length > 0.1
    with pytest.raises(PathError, match=r"radius of curvature 0\.000\d+ m < 0\.001 m"):  # the flange's: a cusp
        Path.from_poses(fp, Rotation.from_matrix(fr).as_quat())
    try:
        robots = {point: ArmRobot(name) for point, name in POINTS.items()}
    except LibraryMissing:
        pytest.skip("the start configuration needs both iiwa14 robots built: pfcgen generate --robot iiwa14 and "
                    "pfcgen generate --robot iiwa14 --tool iiwa14_link_7 --name iiwa14_wrist, then pfcgen build")
    # link 7 on the first pose: the same q from either robot's kinematics, each at its own point
    q_w = start_configuration(robots["wrist"], wp[0], wr[0])
    q_f = start_configuration(robots["flange"], fp[0], fr[0])
    assert np.allclose(q_w, q_f, atol=1e-9) and abs(q_w[2]) < 1e-12
    assert np.allclose(robots["flange"].pose(q_w)[0] - robots["wrist"].pose(q_w)[0], 0.126 * wr[0][:, 2], atol=1e-12)
