"""The simple (selective path) planner: counts, frames, rays that hit the object (MuJoCo C mj_ray)."""

import dataclasses

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mrjax import InputError
from mrjax.models import load_object
from mrjax.planning import Hypotheses, path_directions, path_planner


@dataclasses.dataclass(frozen=True)
class StandInHand:
    """The attributes of mrjax.models.Hand that the planners use."""

    name: str = "standin"
    mu: float = 0.5
    approach_axis: tuple = (0.0, 0.0, 1.0)
    thumb_axis: tuple = (1.0, 0.0, 0.0)
    preshapes: dict = dataclasses.field(default_factory=lambda: {"wide": np.array([0.0, 0.1]), "narrow": np.array([1.0, 0.1])})
    max_aperture: float = 0.16
    palm_standoff: float = 0.06

    @property
    def n_preshape(self):
        return 2


HAND = StandInHand()
# a hand whose palm frame is not the identity convention (approach along -y, thumb along z)
HAND_ODD = StandInHand(name="odd", approach_axis=(0.0, -1.0, 0.0), thumb_axis=(0.0, 0.3, 1.0))


class MeshRaycaster:
    """MuJoCo C mj_ray against the object's mesh triangles (an independent ray-mesh reference)."""

    def __init__(self, mesh):
        spec = mujoco.MjSpec()
        m = spec.add_mesh()
        m.name = "obj"
        m.uservert = mesh.vertices.ravel().tolist()
        m.userface = mesh.faces.ravel().tolist()
        g = spec.worldbody.add_geom()
        g.type = mujoco.mjtGeom.mjGEOM_MESH
        g.meshname = "obj"
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)

    def distances(self, origins, directions, jitter=1e-6):
        """Distance along each ray to the first hit, -1 where it misses.

        A ray through a mesh edge or vertex can slip between triangles in mj_ray; such rays are
        retried shifted sideways by ``jitter`` metres (a hit within 1 micrometre counts).
        """
        gid = np.zeros(1, np.int32)
        out = []
        for o, d in zip(np.asarray(origins, float), np.asarray(directions, float)):
            e1 = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(d, e1)
            best = -1.0
            for off in (0 * e1, jitter * e1, -jitter * e1, jitter * e2, -jitter * e2):
                best = mujoco.mj_ray(self.model, self.data, o + off, d, None, 1, -1, gid)
                if best >= 0:
                    break
            out.append(best)
        return np.array(out)


def rotations(h: Hypotheses) -> np.ndarray:
    q = np.asarray(h.poses[:, 3:], dtype=np.float64)
    return Rotation.from_quat(q, scalar_first=True).as_matrix()


def check_frames(h: Hypotheses, hand) -> None:
    """Unit quaternions, unit approach, and the palm frame maps the hand's approach axis onto it."""
    q = np.asarray(h.poses[:, 3:])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    a = np.asarray(h.approach)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-12)
    R = rotations(h)
    a_palm = np.asarray(hand.approach_axis, float) / np.linalg.norm(hand.approach_axis)
    np.testing.assert_allclose(R @ a_palm, a, atol=1e-9)
    t = R @ np.asarray(hand.thumb_axis, float)  # the thumb axis maps orthogonal to the approach (after projection)
    t_palm = np.asarray(hand.thumb_axis, float)
    t_palm = t_palm - a_palm * (a_palm @ t_palm)
    np.testing.assert_allclose(np.sum((R @ t_palm) * a, axis=1), 0.0, atol=1e-9)
    assert np.all(np.isfinite(t))


@pytest.mark.parametrize("n", [1, 30, 97, 1000])
def test_counts_and_frames(n):
    h = path_planner(load_object("box"), HAND, n=n)
    assert h.n == n and h.poses.shape == (n, 7) and h.preshape.shape == (n, 2) and h.approach.shape == (n, 3)
    assert h.embodiment == "standin" and h.planner == "path"
    assert h.poses.dtype == np.float64  # x64 test session: dtype follows the enabled precision
    check_frames(h, HAND)


@pytest.mark.parametrize("name,aim,path", [("box", "com", "spiral"), ("sphere", "com", "rings"), ("chair_4kg", "surface", "spiral"), ("aeroplane", "surface", "rings")])
def test_rays_hit_the_object_and_palms_start_outside(name, aim, path):
    obj = load_object(name)
    h = path_planner(obj, HAND_ODD, n=120, aim=aim, path=path)
    check_frames(h, HAND_ODD)
    p = np.asarray(h.poses[:, :3])
    d = MeshRaycaster(obj.mesh).distances(p, np.asarray(h.approach))
    assert np.all(d > 0), f"{np.sum(d <= 0)} approach rays miss {name}"
    lo, hi = obj.mesh.bounds
    c, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    assert np.all(np.max(np.abs(p - c) / half, axis=1) > 1.0)  # outside the bounding box
    assert np.all(d >= HAND_ODD.palm_standoff)  # at least the palm stand-off from the surface


def test_aim_com_points_at_the_com():
    h = path_planner(load_object("cylinder"), HAND, n=50, aim="com")
    p, a = np.asarray(h.poses[:, :3]), np.asarray(h.approach)
    np.testing.assert_allclose(a, -p / np.linalg.norm(p, axis=1, keepdims=True), atol=1e-12)


def test_thumb_rotations_and_preshapes_cover_all_combinations():
    h = path_planner(load_object("box"), HAND, n=4 * 2 * 10, n_thumb=4)
    R = rotations(h)
    thumbs = R @ np.array([1.0, 0.0, 0.0])
    # per direction (8 consecutive hypotheses): 4 thumbs 90 degrees apart, each with both pre-shapes
    for k in range(10):
        blk = thumbs[8 * k : 8 * k + 8 : 2]
        G = blk @ blk.T
        np.testing.assert_allclose(np.abs(G[0, 1:]), [0.0, 1.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(np.asarray(h.preshape[8 * k : 8 * k + 8, 0]), [0.0, 1.0] * 4)


def test_directions_uniform_and_elevation_limit():
    u = path_directions(2000, path="spiral")
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(u.mean(0), 0.0, atol=2e-3)  # equal-area spiral: centroid at the centre
    for path in ("spiral", "rings"):
        v = path_directions(300, path=path, min_elevation_deg=10.0)
        assert len(v) == 300 and np.all(v[:, 2] >= np.sin(np.deg2rad(10.0)) - 1e-12)
    h = path_planner(load_object("table_1.9kg"), HAND, n=64, min_elevation_deg=0.0, aim="com")
    lo, hi = load_object("table_1.9kg").mesh.bounds
    assert np.all(np.asarray(h.poses[:, 2]) >= 0.5 * (lo[2] + hi[2]) - 1e-12)


def test_deterministic():
    a = path_planner(load_object("chair_4kg"), HAND, n=77)
    b = path_planner(load_object("chair_4kg"), HAND, n=77)
    np.testing.assert_array_equal(np.asarray(a.poses), np.asarray(b.poses))


def test_bad_inputs():
    obj = load_object("box")
    with pytest.raises(InputError, match="n:"):
        path_planner(obj, HAND, n=0)
    with pytest.raises(InputError, match="aim"):
        path_planner(obj, HAND, n=5, aim="up")
    with pytest.raises(InputError, match="path"):
        path_planner(obj, HAND, n=5, path="zigzag")
    with pytest.raises(InputError, match="preshapes"):
        path_planner(obj, HAND, n=5, preshapes=["fist"])
    with pytest.raises(InputError, match="hand"):
        path_planner(obj, object(), n=5)
    with pytest.raises(InputError, match="thumb_axis"):
        path_planner(obj, StandInHand(thumb_axis=(0.0, 0.0, 2.0)), n=5)


@pytest.mark.parametrize("hand_name", ["barrett", "jaco"])
def test_with_the_real_hands(hand_name):
    from mrjax.models import load_hand

    hand = load_hand(hand_name)
    h = path_planner(load_object("box"), hand, n=50)
    assert h.n == 50 and h.embodiment == hand_name and h.preshape.shape == (50, hand.n_preshape)
    check_frames(h, hand)
    names = list(hand.preshapes)
    np.testing.assert_array_equal(np.asarray(h.preshape[: len(names)]), np.stack([hand.preshapes[k] for k in names]).reshape(len(names), -1))


def test_dtype_follows_the_precision_setting():
    import jax

    with jax.enable_x64(False):
        h = path_planner(load_object("sphere"), HAND, n=10)
        assert h.poses.dtype == np.float32 and h.approach.dtype == np.float32 and h.preshape.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(np.asarray(h.poses[:, 3:]), axis=1), 1.0, atol=1e-6)
