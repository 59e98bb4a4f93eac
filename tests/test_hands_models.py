"""Hand models: published facts encoded in the MJCF, loader contract used by the planners."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mrjax._errors import InputError
from mrjax.models import load_hand


@pytest.mark.parametrize("name", ["barrett", "jaco"])
def test_planner_interface_and_radians(name):
    hand = load_hand(name)
    assert hand.name == name
    assert hand.mu == {"barrett": 0.4, "jaco": 1.0}[name]  # Ch. 5.1
    np.testing.assert_allclose(np.linalg.norm(hand.approach_axis), 1.0)
    np.testing.assert_allclose(np.linalg.norm(hand.thumb_axis), 1.0)
    assert abs(hand.approach_axis @ hand.thumb_axis) < 1e-12
    for v in hand.preshapes.values():
        assert v.shape == (hand.n_preshape,)
    assert hand.max_aperture > 0.05 and hand.palm_standoff > 0
    text = hand.xml_path.read_text()
    assert '<compiler angle="radian"/>' in text
    m = hand.mj_model()
    # every hinge range is in radians: no range above pi (a degree value would be > 3.2)
    assert np.all(m.jnt_range[:, 1] <= np.pi + 1e-6) and np.all(m.jnt_range[:, 1] > 0.5)
    # only capsules and boxes (MJX-fast primitives)
    assert set(m.geom_type.tolist()) <= {mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX}


def test_barrett_published_kinematics():
    """BH8 kinematics: a_w = 25 mm, A1 = 50 mm, A2 = 70 mm, A3 = 50 mm; J2 0-140 deg, J3 0-48 deg; aperture ~335 mm."""
    hand = load_hand("barrett")
    m = hand.mj_model()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    j = {n: i for i, n in enumerate(hand.joint_names)}
    anchor = lambda n: d.xanchor[m.joint(n).id]  # noqa: E731
    np.testing.assert_allclose(np.abs(anchor("f1_spread")[0]), 0.025, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(anchor("f1_prox")[:2] - anchor("f1_spread")[:2]), 0.05, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(anchor("f1_dist") - anchor("f1_prox")), 0.07, atol=1e-9)
    np.testing.assert_allclose(np.degrees(hand.q_upper[j["f1_prox"]]), 140, atol=1e-6)
    np.testing.assert_allclose(np.degrees(hand.q_upper[j["f1_dist"]]), 48, atol=1e-6)
    assert abs(hand.max_aperture - 0.335) < 0.02
    assert hand.fingers[0].ratio == pytest.approx(1 / 3)
    # spread: one pre-shape value moves fingers 1 and 2 mirror-symmetrically; finger 3 has no spread
    q = hand.joints_for(hand.preshapes["opposed"])
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    p1, p2 = d.xanchor[m.joint("f1_prox").id], d.xanchor[m.joint("f2_prox").id]
    np.testing.assert_allclose(p1 * [-1, 1, 1], p2, atol=1e-9)
    np.testing.assert_allclose(p1[1], 0.0, atol=1e-9)  # at 90 deg fingers 1 and 2 face each other


def test_jaco_underactuated_fingers():
    hand = load_hand("jaco")
    assert hand.n_preshape == 0 and len(hand.fingers) == 3
    assert all(f.ratio == 0.0 for f in hand.fingers)
    m = hand.mj_model()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    for f in ("f1", "f2", "f3"):
        np.testing.assert_allclose(np.linalg.norm(d.xanchor[m.joint(f"{f}_dist").id] - d.xanchor[m.joint(f"{f}_prox").id]), 0.044, atol=1e-9)


def test_bad_names_and_preshapes():
    with pytest.raises(InputError, match="name"):
        load_hand("shadow")
    with pytest.raises(InputError, match="preshape"):
        load_hand("barrett").joints_for(np.zeros(3))
