"""Grasp reachability by an arm (Ch. 6.2.2): IK solutions checked with MuJoCo C forward kinematics."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mrjax import coordination as mco
from mrjax import kinematics as mk
from mrjax._errors import InputError
from mrjax.quality import ContactSet
from mrjax.sim import GraspSet


def _grasp_set(T_obj_palm, ok=None):
    G = len(T_obj_palm)
    q = Rotation.from_matrix(T_obj_palm[:, :3, :3]).as_quat()[:, [3, 0, 1, 2]]
    poses = np.concatenate([T_obj_palm[:, :3, 3], q], axis=1)
    pts = np.tile(np.array([[0.05, 0, 0], [-0.05, 0, 0]]), (G, 1, 1))
    cs = ContactSet.create(pts, -pts / 0.05, 0.5)
    return GraspSet(poses=poses, joints=np.zeros((G, 1)), contacts=cs, preshape=np.zeros((G, 0)),
                    ok=np.ones(G, bool) if ok is None else ok, embodiment="jaco")


def _rigid(rng, scale=0.3):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-scale, scale, 3)
    return T


def _mj_site_pose(arm_name, q):
    """Independent reference: MuJoCo C kinematics of the arm's MJCF, the 'ee' site in the base (world) frame."""
    from mrjax.kinematics._arm import ARM_NAMES  # noqa: F401  (the data folder below is the package's)
    from pathlib import Path

    m = mujoco.MjModel.from_xml_path(str(Path(mk.__file__).resolve().parents[2] / "data" / "arms" / f"{arm_name}.xml"))
    d = mujoco.MjData(m)
    for i in range(len(q)):
        d.qpos[m.jnt_qposadr[i]] = q[i]
    mujoco.mj_kinematics(m, d)
    s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
    T = np.eye(4)
    T[:3, :3] = d.site_xmat[s].reshape(3, 3)
    T[:3, 3] = d.site_xpos[s]
    return T


def test_reachable_grasps_solve_to_their_palm_pose():
    arm = mk.load_arm("jaco")
    rng = np.random.default_rng(3)
    T_obj_base, T_ee_palm = _rigid(rng), _rigid(rng, 0.05)
    lo, hi = np.asarray(arm.q_min), np.asarray(arm.q_max)
    qs = rng.uniform(np.maximum(lo, -2.5), np.minimum(hi, 2.5), size=(6, arm.n_dof))
    # palm poses the arm reaches by construction (MuJoCo C forward kinematics), and two far out of reach
    T_near = np.stack([T_obj_base @ _mj_site_pose("jaco", q) @ T_ee_palm for q in qs])
    T_far = np.stack([T_obj_base @ _rigid(rng) for _ in range(2)])
    T_far[:, :3, 3] += 3.0  # 3 m beyond the base: the Jaco reaches about 0.9 m
    ok = np.ones(8, bool)
    ok[5] = False  # a failed closing is never reachable
    gs = _grasp_set(np.concatenate([T_near, T_far]), ok)
    reach, q = mco.grasp_reachability(gs, arm, T_obj_base, T_ee_palm=T_ee_palm, restarts=64)
    np.testing.assert_array_equal(reach, [True] * 5 + [False] * 3)
    for g in range(5):  # the solution puts the palm on the grasp (MuJoCo C as the reference)
        T = T_obj_base @ _mj_site_pose("jaco", q[g]) @ T_ee_palm
        np.testing.assert_allclose(T[:3, 3], T_near[g][:3, 3], atol=2e-3)
        ang = Rotation.from_matrix(T[:3, :3].T @ T_near[g][:3, :3]).magnitude()
        assert ang < 2e-2
        assert np.all(q[g] >= lo - 1e-9) and np.all(q[g] <= hi + 1e-9)
    assert np.all(np.isnan(q[5:]))
    filtered, mask = mco.reachable_grasps(gs, arm, T_obj_base, T_ee_palm=T_ee_palm, restarts=64)
    np.testing.assert_array_equal(np.asarray(filtered.ok), mask)


def test_reachability_bad_inputs():
    arm = mk.load_arm("jaco")
    gs = _grasp_set(np.eye(4)[None])
    with pytest.raises(InputError, match="T_obj_base"):
        mco.grasp_reachability(gs, arm, np.ones((4, 4)))
    with pytest.raises(InputError, match="T_ee_palm"):
        mco.grasp_reachability(gs, arm, np.eye(4), T_ee_palm=np.eye(3))
    with pytest.raises(InputError, match="restarts"):
        mco.grasp_reachability(gs, arm, np.eye(4), restarts=0)
    with pytest.raises(InputError, match="grasps"):
        mco.grasp_reachability(object(), arm, np.eye(4))
