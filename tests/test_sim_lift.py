"""Cooperative lift tests (Ch. 6.2.3-6.2.4): the M1-M5 measurements against independent references (SciPy
rotations, the objects' primitive definitions) and the physics against Coulomb friction and statics."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mrjax._errors import InputError
from mrjax.models import load_hand, load_object
from mrjax.models._objects import model_primitives
from mrjax.planning import Hypotheses
from mrjax.sim import LiftConfig, close_hands, far_points, lift_scene_xml, lift_test, lift_tests, support_points, tilt_deg


def _end_hypothesis(hand, x: float, preshape):
    """Palm at (x, 0, 0) approaching the box end along -sign(x) x, the thumb axis along world +y: the fingers
    squeeze the +-y faces, so that only friction carries the weight."""
    a = np.array([-np.sign(x), 0.0, 0.0])
    yv = np.array([0.0, 1.0, 0.0])
    R = np.stack([np.cross(yv, a), yv, a], axis=1)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.ravel())
    return Hypotheses(poses=np.array([[x, 0.0, 0.0, *q]]), preshape=np.array([preshape], float).reshape(1, -1),
                      approach=a[None], embodiment=hand.name)


@pytest.fixture(scope="module")
def box_grasps():
    hands = [load_hand("barrett"), load_hand("jaco")]
    obj = load_object("box")
    grasps = [close_hands(hands[0], obj, _end_hypothesis(hands[0], -0.3, [0.0]), backend="mujoco"),
              close_hands(hands[1], obj, _end_hypothesis(hands[1], 0.3, []), backend="mujoco")]
    assert all(bool(g.ok[0]) for g in grasps)
    return hands, obj, grasps


def test_tilt_deg_is_the_inclinometer_angle():
    rng = np.random.default_rng(0)
    for _ in range(50):
        axis = np.array([*rng.normal(size=2), 0.0])
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0.0, np.pi)
        yaw = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi))
        R = (Rotation.from_rotvec(angle * axis) * yaw).as_matrix()  # a yaw first never tilts
        assert tilt_deg(R) == pytest.approx(np.degrees(angle), abs=1e-9)
    assert tilt_deg(Rotation.from_euler("z", 1.0).as_matrix()) == pytest.approx(0.0, abs=1e-9)


def test_support_points_are_the_table_legs():
    obj = load_object("table_1.9kg")
    pts = support_points(obj.mesh)
    # independent reference: the legs of the table's primitive definition (model frame, floor z = 0)
    legs = [p for p in model_primitives("table_1.9kg") if p.kind == "cylinder"]
    T_obj_model = np.linalg.inv(np.asarray(obj.T_model_obj))
    ref = np.array([(T_obj_model @ np.array([*np.asarray(p.T_obj_prim)[:2, 3], 0.0, 1.0]))[:3] for p in legs])
    assert pts.shape == (4, 3)
    d = np.linalg.norm(pts[:, None] - ref[None], axis=-1)
    assert np.all(d.min(axis=1) < 2e-3) and len(set(d.argmin(axis=1))) == 4
    # a sphere stands on one point, under its centre of mass
    sphere = load_object("sphere")
    sp = support_points(sphere.mesh)
    assert sp.shape == (1, 3)
    np.testing.assert_allclose(sp[0, :2], 0.0, atol=1e-9)
    assert sp[0, 2] == pytest.approx(sphere.mesh.bounds[0, 2], abs=1e-3)


def test_far_points_are_box_corners_in_different_directions():
    obj = load_object("box")
    p = far_points(obj.mesh, 3)
    half_diag = np.hypot(*(obj.mesh.extents[:2] / 2))
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), half_diag, rtol=1e-6)
    np.testing.assert_allclose(p[:, 2], obj.mesh.bounds[1, 2], atol=1e-9)  # the top, where a weight is put
    az = np.degrees(np.arctan2(p[:, 1], p[:, 0]))
    sep = np.abs((az[:, None] - az[None] + 180) % 360 - 180)
    # three different corners (a box has no three corners 60 degrees apart: the third is the farthest left)
    assert np.all(sep[~np.eye(3, dtype=bool)] >= 53.0)


def test_scene_has_each_hand_and_the_object_mass(box_grasps):
    hands, obj, grasps = box_grasps
    xml = lift_scene_xml(hands, obj, [np.asarray(g.poses[0]) for g in grasps], [np.asarray(g.joints[0]) for g in grasps])
    m = mujoco.MjModel.from_xml_string(xml)
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
    assert m.body_mass[b] == pytest.approx(obj.mass)
    np.testing.assert_allclose(np.sort(m.body_inertia[b]), np.sort(np.linalg.eigvalsh(obj.inertia)), rtol=1e-6)
    assert m.nu == sum(h.n_joints for h in hands) and m.nmocap == 2
    # the hands' friction (Ch. 5.1) on their geoms, none on the object's (MuJoCo takes the larger one)
    for r, h in enumerate(hands):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"h{r}_palm")
        assert m.geom_friction[g, 0] == pytest.approx(h.mu)


def test_friction_grasp_lifts_and_holds(box_grasps):
    hands, obj, grasps = box_grasps
    cfg = LiftConfig()
    res = lift_test(hands, obj, grasps, (0, 0), config=cfg)
    assert res.lifted and res.m4 == 1.0 and not res.slip.any()
    # the object follows the palms: at the end of the hold (before the weights) it is up by the lift height
    t_hold = cfg.grip_time + cfg.lift_time + cfg.hold_time
    z = res.trace_pos[np.searchsorted(res.trace_t, t_hold - 1e-9), 2]
    assert z == pytest.approx(cfg.lift_height, abs=5e-3)
    assert res.m1 < 1.0
    # 200 g at the centre of mass adds no torque: the tilt stays (statics), within a tenth of a degree
    assert abs(res.m2 - res.m1) < 0.1
    assert res.m5 < 0.5  # lowered back within 5 mm
    assert np.all(res.contacts_lifted > 0) and not res.below_table.any()
    d = res.as_dict()
    assert set(d) >= {"M1", "M2", "M3", "M4", "M5", "lifted"} and d["M4"] == 1.0


def test_low_friction_drops_the_object(box_grasps):
    # Coulomb: the squeeze (~100 N per hand) times mu = 0.01 cannot carry the 4.9 N weight
    hands, obj, grasps = box_grasps
    res = lift_test(hands, obj, grasps, (0, 0), config=LiftConfig(hand_friction=(0.01, 0.01)))
    assert not res.lifted and res.m4 == 0.0 and np.all(res.push_scores == 0.0)
    assert res.trace_pos[:, 2].max() < 0.5 * LiftConfig().lift_height
    # a heavy object is not held by force-limited back-drivable fingers either
    heavy = dataclasses.replace(obj, mass=50.0, inertia=np.asarray(obj.inertia) * 100.0)
    res = lift_test(hands, heavy, grasps, (0, 0), config=LiftConfig(finger_hold="torque"))
    assert not res.lifted and res.m4 == 0.0


def test_lift_tests_runs_each_combination(box_grasps):
    hands, obj, grasps = box_grasps
    cfg = LiftConfig(n_pushes=1, hold_time=0.2, weight_time=0.2, release_time=0.2)
    res = lift_tests(hands, obj, grasps, np.zeros((2, 2), int), config=cfg)
    assert len(res) == 2 and res[0].m1 == res[1].m1  # deterministic
    assert res[0].push_scores.shape == (1,) and res[0].slip.shape == (1, 2)


def test_lift_bad_inputs(box_grasps):
    hands, obj, grasps = box_grasps
    with pytest.raises(InputError, match=r"hands\[1\]: expected a mrjax.models.Hand"):
        lift_test([hands[0], "jaco"], obj, grasps, (0, 0))
    with pytest.raises(InputError, match="index"):
        lift_test(hands, obj, grasps, (0, 1))
    with pytest.raises(InputError, match="index"):
        lift_test(hands, obj, grasps, (0,))
    with pytest.raises(InputError, match="grasps"):
        lift_test(hands, obj, grasps[:1], (0, 0))
    with pytest.raises(InputError, match=r"grasps\[1\]"):
        lift_test(hands, obj, [grasps[0], grasps[0]], (0, 0))
    with pytest.raises(InputError, match="hand_friction"):
        lift_test(hands, obj, grasps, (0, 0), config=LiftConfig(hand_friction=(0.4,)))
    with pytest.raises(InputError, match="lift_height"):
        LiftConfig(lift_height=-0.1)
    with pytest.raises(InputError, match="push_direction"):
        LiftConfig(push_direction="up")
    with pytest.raises(InputError, match="finger_hold"):
        LiftConfig(finger_hold="glue")
    with pytest.raises(InputError, match="obj"):
        lift_test(hands, object(), grasps, (0, 0))
    with pytest.raises(InputError, match="combos"):
        lift_tests(hands, obj, grasps, np.zeros((2, 3), int))
    failed = dataclasses.replace(grasps[1], ok=np.zeros(1, bool))
    with pytest.raises(InputError, match="failed to close"):
        lift_test(hands, obj, [grasps[0], failed], (0, 0))


def test_three_robots_lift_together(box_grasps):
    # N = 3 (as Exp. 4): a third hand on the top face; the lift holds with the hands' friction, and with
    # mu = 0.01 on every hand nothing carries the weight (the top hand only presses down)
    hands, obj, grasps = box_grasps
    top = load_hand("jaco")
    a, yv = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.stack([np.cross(yv, a), yv, a], axis=1).ravel())
    hyp = Hypotheses(poses=np.array([[0.0, 0.0, 0.3, *q]]), preshape=np.zeros((1, 0)), approach=a[None],
                     embodiment="jaco")
    g3 = close_hands(top, obj, hyp, backend="mujoco")
    assert bool(g3.ok[0])
    res = lift_test([*hands, top], obj, [*grasps, g3], (0, 0, 0))
    assert res.lifted and res.m4 == 1.0 and res.slip.shape == (3, 3) and res.below_table.shape == (3,)
    cfg = LiftConfig(hand_friction=(0.01, 0.01, 0.01))
    assert not lift_test([*hands, top], obj, [*grasps, g3], (0, 0, 0), config=cfg).lifted


def test_lift_tests_in_processes_equal_serial(box_grasps):
    hands, obj, grasps = box_grasps
    cfg = LiftConfig(n_pushes=1, hold_time=0.2, weight_time=0.2, release_time=0.2)
    combos = np.zeros((2, 2), int)
    serial = lift_tests(hands, obj, grasps, combos, config=cfg)
    par = lift_tests(hands, obj, grasps, combos, config=cfg, processes=2)
    assert [r.as_dict() for r in par] == [r.as_dict() for r in serial]
    with pytest.raises(InputError, match="processes"):
        lift_tests(hands, obj, grasps, combos, processes=0)


def test_diverged_simulation_is_an_error_not_a_reset(box_grasps):
    # MuJoCo silently resets a diverged simulation (mjWARN_BADQACC); lift_test must not report metrics then
    hands, obj, grasps = box_grasps
    with pytest.raises(FloatingPointError, match="diverged"):
        lift_test(hands, obj, grasps, (0, 0), config=LiftConfig(fingertip_force=1e12, squeeze=1e-6))
