"""Grasp database: exact round trip, corruption/truncation/version errors, atomic writes."""

import hashlib
import io
import json
import os

import jax.numpy as jnp
import numpy as np
import pytest

import mrjax
import mrjax._io
from mrjax import FormatError, InputError
from mrjax.graspdb import MAGIC, VERSION, load_grasps, save_grasps
from mrjax.models import load_object
from mrjax.planning import Hypotheses
from mrjax.quality._containers import ContactSet
from mrjax.sim._graspset import GraspSet


def make_set(G=12, C=6, J=8, P=2, seed=0, mu_t=True):
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((G, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    poses = np.concatenate([rng.standard_normal((G, 3)), q], axis=1)
    a = rng.standard_normal((G, 3))
    hyps = Hypotheses(
        poses=jnp.asarray(poses), preshape=jnp.asarray(rng.uniform(size=(G, P))), approach=jnp.asarray(a / np.linalg.norm(a, axis=1, keepdims=True)), embodiment="barrett", planner="primitive"
    )
    cs = ContactSet.create(
        rng.standard_normal((G, C, 3)), rng.standard_normal((G, C, 3)), 0.4, mask=rng.uniform(size=(G, C)) > 0.3, mu_t=0.01 if mu_t else None
    )
    grasps = GraspSet(
        poses=jnp.asarray(poses + 0.01), joints=jnp.asarray(rng.uniform(size=(G, J))), contacts=cs, preshape=hyps.preshape, ok=jnp.asarray(rng.uniform(size=G) > 0.2), embodiment="barrett"
    )
    quals = {"epsilon": rng.uniform(size=G), "force_closure": rng.uniform(size=G) > 0.5}
    return hyps, grasps, quals


@pytest.fixture
def saved(tmp_path):
    obj = load_object("box")
    hyps, grasps, quals = make_set()
    path = save_grasps(tmp_path / "box_barrett.npz", obj, hypotheses=hyps, grasps=grasps, qualities=quals, provenance={"planner": {"n": 12}, "seed": 7})
    return path, obj, hyps, grasps, quals


def test_round_trip_exact(saved):
    path, obj, hyps, grasps, quals = saved
    rec = load_grasps(path, obj=obj, embodiment="barrett")
    assert rec.object_name == "box" and rec.mesh_sha256 == obj.mesh_sha256 and rec.n == 12 and rec.version == VERSION
    assert rec.hypotheses.planner == "primitive" and rec.grasps.embodiment == "barrett"
    for f in ("poses", "preshape", "approach"):
        a, b = np.asarray(getattr(rec.hypotheses, f)), np.asarray(getattr(hyps, f))
        assert a.dtype == b.dtype and np.array_equal(a, b)
    for f in ("poses", "joints", "preshape", "ok"):
        assert np.array_equal(np.asarray(getattr(rec.grasps, f)), np.asarray(getattr(grasps, f)))
    for f in ("points", "normals", "mu", "mask", "mu_t"):
        a, b = np.asarray(getattr(rec.grasps.contacts, f)), np.asarray(getattr(grasps.contacts, f))
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert set(rec.qualities) == set(quals)
    for k in quals:
        assert np.array_equal(rec.qualities[k], quals[k]) and rec.qualities[k].dtype == quals[k].dtype
    assert rec.provenance["seed"] == 7 and rec.provenance["planner"] == {"n": 12}
    assert rec.provenance["mrjax_version"] == mrjax.__version__ and "created_utc" in rec.provenance


def test_hypotheses_only_and_grasps_without_mu_t(tmp_path):
    hyps, grasps, _ = make_set(mu_t=False)
    p1 = save_grasps(tmp_path / "h.npz", ("box", "a" * 64), hypotheses=hyps)
    r1 = load_grasps(p1)
    assert r1.grasps is None and r1.qualities == {} and np.array_equal(np.asarray(r1.hypotheses.poses), np.asarray(hyps.poses))
    p2 = save_grasps(tmp_path / "g.npz", ("box", "a" * 64), grasps=grasps)
    r2 = load_grasps(p2)
    assert r2.hypotheses is None and r2.grasps.contacts.mu_t is None


def test_every_flipped_byte_is_detected(saved):
    path = saved[0]
    data = path.read_bytes()
    positions = np.unique(np.linspace(0, len(data) - 1, 160).astype(int))
    for pos in positions:
        bad = bytearray(data)
        bad[pos] ^= 0x01
        path.write_bytes(bytes(bad))
        with pytest.raises(FormatError):
            load_grasps(path)
    path.write_bytes(data)
    load_grasps(path)


@pytest.mark.parametrize("keep", [0, 5, 17, 100, -1])
def test_truncated_file(saved, keep):
    path = saved[0]
    data = path.read_bytes()
    path.write_bytes(data[: (len(data) + keep) if keep < 0 else keep])
    with pytest.raises(FormatError, match="truncated|magic"):
        load_grasps(path)


def _rewrite_header(path, edit):
    """Re-pack a valid file with an edited header (valid outer checksum), as a future writer would."""
    raw = path.read_bytes()
    n = len(MAGIC) + 8
    payload = raw[n:-32]
    with np.load(io.BytesIO(payload)) as z:
        members = {k: z[k] for k in z.files}
    header = json.loads(bytes(members["__header__"]).decode())
    edit(header, members)
    members["__header__"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **members)
    p = buf.getvalue()
    path.write_bytes(MAGIC + len(p).to_bytes(8, "little") + p + hashlib.sha256(p).digest())


def test_wrong_version_and_format(saved):
    path = saved[0]
    _rewrite_header(path, lambda h, m: h.update(version=VERSION + 1))
    with pytest.raises(FormatError, match="newer"):
        load_grasps(path)
    _rewrite_header(path, lambda h, m: h.update(version=VERSION, format="something.else"))
    with pytest.raises(FormatError, match="format"):
        load_grasps(path)


def test_inner_checksums_and_member_table(saved):
    path = saved[0]

    def tamper(h, m):
        m["quality__epsilon"] = m["quality__epsilon"] + 1.0

    _rewrite_header(path, tamper)
    with pytest.raises(FormatError, match="checksum mismatch in array 'quality__epsilon'"):
        load_grasps(path)

    def drop(h, m):
        del m["contact__mask"]

    path2 = saved[0]
    save_grasps(path2, saved[1], hypotheses=saved[2], grasps=saved[3], qualities=saved[4])
    _rewrite_header(path2, drop)
    with pytest.raises(FormatError, match="missing"):
        load_grasps(path2)


def test_wrong_object_or_embodiment(saved):
    path = saved[0]
    with pytest.raises(FormatError, match="belong"):
        load_grasps(path, obj=load_object("cylinder"))
    with pytest.raises(FormatError, match="embodiment"):
        load_grasps(path, embodiment="jaco")
    with pytest.raises(FormatError, match="not a mrjax"):
        (path.parent / "x.npz").write_bytes(b"PK\x03\x04 something else")
        load_grasps(path.parent / "x.npz")
    with pytest.raises(FormatError, match="cannot read"):
        load_grasps(path.parent / "missing.npz")


def test_atomic_write_keeps_the_old_file(saved, monkeypatch):
    path, obj, hyps, grasps, quals = saved
    before = path.read_bytes()

    def boom(fd):
        raise OSError("disk full")

    monkeypatch.setattr(mrjax._io.os, "fsync", boom)
    with pytest.raises(OSError, match="disk full"):
        save_grasps(path, obj, hypotheses=make_set(seed=1)[0])
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temp file left behind
    load_grasps(path, obj=obj)


def test_bad_inputs(tmp_path):
    hyps, grasps, quals = make_set()
    with pytest.raises(InputError, match="at least one"):
        save_grasps(tmp_path / "a.npz", ("box", "0" * 64))
    with pytest.raises(InputError, match="leading axis"):
        save_grasps(tmp_path / "a.npz", ("box", "0" * 64), hypotheses=hyps, qualities={"eps": np.zeros(5)})
    with pytest.raises(InputError, match="embodiment"):
        save_grasps(tmp_path / "a.npz", ("box", "0" * 64), hypotheses=hyps, grasps=GraspSet(**{**grasps.__dict__, "embodiment": "jaco"}))
    with pytest.raises(InputError, match="provenance"):
        save_grasps(tmp_path / "a.npz", ("box", "0" * 64), hypotheses=hyps, provenance={"f": object()})
    with pytest.raises(InputError, match="obj"):
        save_grasps(tmp_path / "a.npz", 42, hypotheses=hyps)
    assert not os.path.exists(tmp_path / "a.npz")
