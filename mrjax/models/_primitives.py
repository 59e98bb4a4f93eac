"""Shape primitives (box, cylinder, sphere), solid voxelisation, and automatic
primitive decomposition of a mesh (Miller et al.'s planner input, Ch. 5.1, 6.1).

The dissertation decomposed objects into primitives *by hand* ("requires manual
decomposition of objects with primitives", Ch. 5.1; Fig. 6.2 (d)). Here the
decomposition is automatic: :func:`fit_primitives` voxelises the solid and
recursively cuts it by planes, at each node keeping the primitive (box,
cylinder or sphere) that matches the voxels best (intersection over union),
and cutting where the fits of the two sides leave the least misfit volume. Connected
components are split at every step, so the four legs of a table become four
parts.

Why hand-written: trimesh's voxeliser marks surface voxels and fills them
afterwards (slow, and ``Trimesh.contains`` needs the optional ``rtree``); the
column-parity scan below gives the solid occupancy of a closed mesh in a few
vectorised numpy lines. trimesh has no primitive fitter, and its
``convex_decomposition`` needs an external V-HACD/CoACD backend, so the
convex collision parts of scanned meshes come from the same voxel split
(:func:`convex_parts_from_labels`).
"""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Any, Mapping

import numpy as np
import trimesh
from scipy import ndimage

from mrjax._errors import InputError

KINDS = ("box", "cylinder", "sphere")

# Facets used when a cylinder or sphere primitive is turned into a mesh.
CYLINDER_SECTIONS = 32
SPHERE_SUBDIVISIONS = 3


@dataclasses.dataclass(frozen=True)
class Primitive:
    """One shape primitive placed in the object frame.

    Attributes:
        kind: ``"box"``, ``"cylinder"`` or ``"sphere"``.
        params: ``{"extents": (3,)}`` full side lengths [m] for a box;
            ``{"radius": r, "height": h}`` for a cylinder whose axis is the
            primitive frame's z axis; ``{"radius": r}`` for a sphere.
        T_obj_prim: ``(4, 4)`` pose of the primitive frame (its centre) in the
            object frame.
    """

    kind: str
    params: Mapping[str, Any]
    T_obj_prim: np.ndarray

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InputError(f"kind: expected one of {KINDS}, got {self.kind!r}")
        T = np.asarray(self.T_obj_prim, dtype=np.float64)
        if T.shape != (4, 4):
            raise InputError(f"T_obj_prim: expected shape (4, 4), got {T.shape}")
        object.__setattr__(self, "T_obj_prim", T)
        object.__setattr__(self, "params", {k: (np.asarray(v, dtype=np.float64) if k == "extents" else float(v)) for k, v in self.params.items()})

    @property
    def center(self) -> np.ndarray:
        """``(3,)`` primitive centre in the object frame [m]."""
        return self.T_obj_prim[:3, 3]

    @property
    def volume(self) -> float:
        """Analytic volume [m^3]."""
        if self.kind == "box":
            return float(np.prod(self.params["extents"]))
        if self.kind == "cylinder":
            return float(np.pi * self.params["radius"] ** 2 * self.params["height"])
        return float(4.0 / 3.0 * np.pi * self.params["radius"] ** 3)

    @property
    def mjcf_size(self) -> np.ndarray:
        """MuJoCo geom ``size``: box half extents (3,), sphere radius (1,), cylinder (radius, half height) (2,)."""
        if self.kind == "box":
            return 0.5 * self.params["extents"]
        if self.kind == "cylinder":
            return np.array([self.params["radius"], 0.5 * self.params["height"]])
        return np.array([self.params["radius"]])

    def transformed(self, T_new_obj: np.ndarray) -> "Primitive":
        """The same primitive expressed in another frame (``T_new_obj @ T_obj_prim``)."""
        return Primitive(self.kind, dict(self.params), np.asarray(T_new_obj, dtype=np.float64) @ self.T_obj_prim)

    def mesh(self) -> trimesh.Trimesh:
        """Closed convex triangle mesh of the primitive in the object frame."""
        if self.kind == "box":
            m = trimesh.creation.box(extents=self.params["extents"])
        elif self.kind == "cylinder":
            m = trimesh.creation.cylinder(radius=self.params["radius"], height=self.params["height"], sections=CYLINDER_SECTIONS)
        else:
            m = trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=self.params["radius"])
        m.apply_transform(self.T_obj_prim)
        return m

    def contains(self, p_obj: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: which object-frame points ``(N, 3)`` lie inside (analytic)."""
        p = (np.asarray(p_obj, dtype=np.float64) - self.center) @ self.T_obj_prim[:3, :3]
        if self.kind == "box":
            return np.all(np.abs(p) <= 0.5 * self.params["extents"], axis=-1)
        if self.kind == "cylinder":
            return (np.hypot(p[:, 0], p[:, 1]) <= self.params["radius"]) & (np.abs(p[:, 2]) <= 0.5 * self.params["height"])
        return np.linalg.norm(p, axis=-1) <= self.params["radius"]

    def to_json(self) -> dict:
        return {
            "kind": self.kind,
            "params": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.params.items()},
            "T_obj_prim": self.T_obj_prim.tolist(),
        }


def make_T(R: np.ndarray | None = None, p=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Homogeneous ``(4, 4)`` transform from a rotation ``(3, 3)`` and a translation ``(3,)``."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = p
    return T


def rot_to_z(axis) -> np.ndarray:
    """A rotation whose third column is the unit vector ``axis`` (right-handed)."""
    z = np.asarray(axis, dtype=np.float64)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


# ----------------------------------------------------------------------------
# Solid voxelisation by column parity
# ----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class VoxelGrid:
    """Solid occupancy of a closed mesh on a regular grid.

    Attributes:
        occ: ``(nx, ny, nz)`` bool, True where the voxel centre is inside.
        origin: ``(3,)`` centre of voxel ``(0, 0, 0)`` [m].
        pitch: voxel edge length [m].
    """

    occ: np.ndarray
    origin: np.ndarray
    pitch: float

    def centers(self, idx: np.ndarray | None = None) -> np.ndarray:
        """``(N, 3)`` centres of the voxels ``idx (N, 3)`` (default: all occupied)."""
        if idx is None:
            idx = np.argwhere(self.occ)
        return self.origin + self.pitch * idx

    def lookup(self, p: np.ndarray) -> np.ndarray:
        """``(N,)`` bool occupancy at points ``p (N, 3)`` (False outside the grid)."""
        ijk = np.rint((np.asarray(p) - self.origin) / self.pitch).astype(np.int64)
        inb = np.all((ijk >= 0) & (ijk < np.array(self.occ.shape)), axis=1)
        out = np.zeros(len(ijk), dtype=bool)
        out[inb] = self.occ[tuple(ijk[inb].T)]
        return out


def raster_pairs(xy: np.ndarray, origin, pitch: float, shape) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Grid points ``origin + pitch * (i, j)`` inside 2-D triangles ``xy (F, 3, 2)``.

    The scan-conversion step shared by the voxeliser and the depth renderer of
    :mod:`mrjax.models._scan`: every triangle is paired with the grid points of
    its bounding box and kept where the 2-D barycentric coordinates are all
    non-negative.

    Returns:
        ``f`` triangle index, ``i``, ``j`` grid indices, and ``bary (K, 3)``
        barycentric coordinates of each (triangle, grid point) pair.
    """
    origin = np.asarray(origin, dtype=np.float64)
    lo, hi = xy.min(1), xy.max(1)
    i0 = np.clip(np.ceil((lo[:, 0] - origin[0]) / pitch), 0, shape[0] - 1).astype(np.int64)
    i1 = np.clip(np.floor((hi[:, 0] - origin[0]) / pitch), -1, shape[0] - 1).astype(np.int64)
    j0 = np.clip(np.ceil((lo[:, 1] - origin[1]) / pitch), 0, shape[1] - 1).astype(np.int64)
    j1 = np.clip(np.floor((hi[:, 1] - origin[1]) / pitch), -1, shape[1] - 1).astype(np.int64)
    ni = np.maximum(i1 - i0 + 1, 0)
    nj = np.maximum(j1 - j0 + 1, 0)
    cnt = ni * nj
    f = np.repeat(np.arange(len(xy)), cnt)
    loc = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)  # index within each bbox
    ii = i0[f] + loc // np.maximum(nj[f], 1)
    jj = j0[f] + loc % np.maximum(nj[f], 1)
    px = origin[0] + pitch * ii
    py = origin[1] + pitch * jj
    ax, ay, bx, by, cx, cy = xy[f, 0, 0], xy[f, 0, 1], xy[f, 1, 0], xy[f, 1, 1], xy[f, 2, 0], xy[f, 2, 1]
    det = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy)
    ok = np.abs(det) > 1e-300
    sdet = np.where(ok, det, 1.0)
    l1 = ((by - cy) * (px - cx) + (cx - bx) * (py - cy)) / sdet
    l2 = ((cy - ay) * (px - cx) + (ax - cx) * (py - cy)) / sdet
    l3 = 1.0 - l1 - l2
    inside = ok & (l1 >= 0) & (l2 >= 0) & (l3 >= 0)
    return f[inside], ii[inside], jj[inside], np.stack([l1, l2, l3], axis=1)[inside]


def voxelize_solid(mesh: trimesh.Trimesh, pitch: float) -> VoxelGrid:
    """Voxelise the solid bounded by ``mesh`` (closed) by z-column ray parity.

    For every grid column ``(x_i, y_j)`` the vertical line is intersected with
    all triangles; a voxel centre is inside when an odd number of crossings lie
    below it (cumulative sum of crossing counts along z, modulo 2). Column
    centres are shifted by a small irrational fraction of the pitch so that no
    line passes exactly through a mesh edge or vertex of axis-aligned meshes.
    """
    if pitch <= 0:
        raise InputError(f"pitch: expected a positive voxel size, got {pitch}")
    lo, hi = mesh.bounds
    shift = pitch * np.array([0.0131, 0.0173, 0.0])
    origin = lo - pitch + shift
    shape = np.ceil((hi - origin) / pitch).astype(int) + 2
    tri = mesh.triangles  # (F, 3, 3)
    f, ii, jj, bary = raster_pairs(tri[:, :, :2], origin[:2], pitch, shape[:2])
    z = np.sum(bary * tri[f, :, 2], axis=1)
    kk = np.clip(np.floor((z - origin[2]) / pitch).astype(np.int64) + 1, 0, shape[2])
    counts = np.zeros((shape[0], shape[1], shape[2] + 1), dtype=np.int64)
    np.add.at(counts, (ii, jj, kk), 1)
    occ = (np.cumsum(counts, axis=2)[:, :, : shape[2]] % 2).astype(bool)
    return VoxelGrid(occ=occ, origin=origin, pitch=float(pitch))


# ----------------------------------------------------------------------------
# Enclosing primitive fits and the recursive split
# ----------------------------------------------------------------------------


def _frames(p: np.ndarray) -> list[np.ndarray]:
    """Candidate orientations: the object axes and (when different) the principal axes of ``p``."""
    R = [np.eye(3)]
    if len(p) >= 4:
        _, vec = np.linalg.eigh(np.cov((p - p.mean(0)).T))
        vec = vec[:, ::-1].copy()
        if np.linalg.det(vec) < 0:
            vec[:, 2] *= -1
        if np.min(np.max(np.abs(vec), axis=0)) < 0.999:
            R.append(vec)
    return R


_MAX_IOU_SAMPLES = 2000  # IoU counts use at most this many (evenly strided) voxels


def fit_primitive(p: np.ndarray, pitch: float) -> tuple[Primitive, float]:
    """The box / cylinder / sphere that best matches voxel centres ``p (N, 3)``.

    Each voxel is a cube of side ``pitch``. Candidates in each frame of
    :func:`_frames`: the bounding box of the voxels; for each axis a cylinder
    of the voxels' length whose radius matches their volume
    (``r = sqrt(V / (pi h))``) centred on their centroid; a sphere of equal
    volume at the centroid. The score is the intersection over union of the
    voxels and the primitive, ``I / (|V| + |P| - I)``, with ``I`` the voxels
    whose centre lies inside the primitive and ``|P|`` its analytic volume in
    voxels. Returns the best primitive and its IoU.
    """
    n = len(p)
    vol = n * pitch**3
    half = 0.5 * pitch
    best: tuple[Primitive, float] | None = None
    mean = p.mean(0)
    stride = max(1, n // _MAX_IOU_SAMPLES)
    sub = p[::stride]
    scale = n / len(sub)
    for R in _frames(p):
        q = p @ R
        lo, hi = q.min(0) - half, q.max(0) + half
        ext = hi - lo
        cands = [Primitive("box", {"extents": ext}, make_T(R, R @ (0.5 * (lo + hi))))]
        for ax in range(3):
            o = [k for k in range(3) if k != ax]
            cq = mean @ R
            cq[ax] = 0.5 * (lo[ax] + hi[ax])
            Rc = np.stack([R[:, o[0]], R[:, o[1]], R[:, ax]], axis=1)
            if np.linalg.det(Rc) < 0:
                Rc[:, 0] *= -1
            r = np.sqrt(vol / (np.pi * ext[ax]))
            cands.append(Primitive("cylinder", {"radius": r, "height": ext[ax]}, make_T(Rc, R @ cq)))
        cands.append(Primitive("sphere", {"radius": (3.0 * vol / (4.0 * np.pi)) ** (1.0 / 3.0)}, make_T(None, mean)))
        for cand in cands:
            inter = scale * float(np.count_nonzero(cand.contains(sub)))
            iou = inter / (n + cand.volume / pitch**3 - inter)
            if best is None or iou > best[1]:
                best = (cand, iou)
    assert best is not None
    return best


def _components(idx: np.ndarray) -> list[np.ndarray]:
    """Split voxel indices ``(N, 3)`` into 26-connected components (largest first)."""
    lo = idx.min(0)
    loc = idx - lo
    g = np.zeros(loc.max(0) + 1, dtype=bool)
    g[tuple(loc.T)] = True
    lab, n = ndimage.label(g, structure=np.ones((3, 3, 3)))
    if n == 1:
        return [idx]
    labels = lab[tuple(loc.T)]
    comps = [idx[labels == k] for k in range(1, n + 1)]
    return sorted(comps, key=len, reverse=True)


def _misfit(idx: np.ndarray, grid: VoxelGrid, min_voxels: int) -> float:
    """Symmetric-difference volume (in voxels) of the best primitive fits of the components of ``idx``."""
    total = 0.0
    for comp in _components(idx):
        n = len(comp)
        if n < min_voxels:
            total += n
            continue
        _, iou = fit_primitive(grid.centers(comp), grid.pitch)
        # |V xor P| = |V u P| - |V n P| = |V u P| (1 - iou); |V u P| >= |V|
        total += n * (1.0 - iou) / max(iou, 1e-9) + n * (1.0 - iou)
    return total


def _junction_cuts(t: np.ndarray, pitch: float, n_cuts: int) -> np.ndarray:
    """Candidate cut positions along one axis: where the voxel cross-section changes most.

    Primitives meet where the area profile ``A(t)`` (voxels per layer) jumps;
    the ``n_cuts`` largest jumps of at least 20 % are returned, between layers.
    """
    tl = t.min()
    b = np.floor((t - tl) / pitch + 0.5).astype(np.int64)
    A = np.bincount(b).astype(np.float64)
    if len(A) < 2:
        return np.empty(0)
    jump = np.abs(np.diff(A))
    rel = jump / np.maximum(np.maximum(A[:-1], A[1:]), 1.0)
    order = [k for k in np.argsort(-jump, kind="stable") if rel[k] >= 0.2]
    picked: list[int] = []
    for k in order:
        if all(abs(k - j) > 1 for j in picked):
            picked.append(k)
        if len(picked) == n_cuts:
            break
    return tl + (np.array(picked, dtype=np.float64) + 0.5) * pitch


_FREE_CUTS = 2  # cut depths at which a cut is taken even if it does not lower the misfit at once
_MERGE_GAP = 3  # voxels
_MERGE_SLACK = 0.03  # IoU a merge may lose against its parts


def _merge(parts: list, grid: VoxelGrid, min_iou: float) -> list:
    """Greedily merge pairs of fitted parts whose union one primitive matches with IoU >= ``min_iou``.

    Undoes over-segmentation by the cuts, e.g. a table leg cut in two by a
    shelf it passes through. Only parts whose voxel bounding boxes are at
    most ``_MERGE_GAP`` voxels apart are tried, and the merged fit must be
    nearly as good as the parts' (voxel-weighted) IoU. The pair with the best
    union IoU is merged first.
    """
    parts = list(parts)
    memo: dict[tuple[int, int], tuple[float, Primitive] | None] = {}
    ids = list(range(len(parts)))  # stable ids so that evaluated pairs are not refitted
    next_id = len(parts)
    while True:
        best = None
        fitted = [k for k, (_, pr, _) in enumerate(parts) if pr is not None]
        boxes = {k: (parts[k][0].min(0), parts[k][0].max(0)) for k in fitted}
        for i_, i in enumerate(fitted):
            for j in fitted[i_ + 1 :]:
                key = (ids[i], ids[j])
                if key not in memo:
                    memo[key] = None
                    gap = np.maximum(boxes[j][0] - boxes[i][1], boxes[i][0] - boxes[j][1])
                    if np.max(gap) <= _MERGE_GAP:
                        ni, nj = len(parts[i][0]), len(parts[j][0])
                        need = max(min_iou, (ni * parts[i][2] + nj * parts[j][2]) / (ni + nj) - _MERGE_SLACK)
                        prim, iou = fit_primitive(grid.centers(np.concatenate([parts[i][0], parts[j][0]])), grid.pitch)
                        if iou >= need:
                            memo[key] = (iou, prim)
                if memo[key] is not None and (best is None or memo[key][0] > best[0]):
                    best = (memo[key][0], i, j, memo[key][1])
        if best is None:
            return parts
        iou, i, j, prim = best
        idx = np.concatenate([parts[i][0], parts[j][0]])
        parts = [pt for k, pt in enumerate(parts) if k not in (i, j)] + [(idx, prim, iou)]
        ids = [q for k, q in enumerate(ids) if k not in (i, j)] + [next_id]
        next_id += 1


def _absorb_small(parts: list, grid: VoxelGrid, min_count: float) -> list:
    """Give the voxels of parts smaller than ``min_count`` to the nearest large part (its primitive is kept)."""
    from scipy.spatial import cKDTree

    big = [pt for pt in parts if len(pt[0]) >= min_count and pt[1] is not None]
    small = [pt for pt in parts if not (len(pt[0]) >= min_count and pt[1] is not None)]
    if not big or not small:
        return parts
    owner = np.concatenate([np.full(len(pt[0]), k) for k, pt in enumerate(big)])
    tree = cKDTree(np.concatenate([pt[0] for pt in big]))
    extra: list[list[np.ndarray]] = [[] for _ in big]
    for comp, _, _ in small:
        _, nn = tree.query(comp)
        for k in np.unique(owner[nn]):
            extra[k].append(comp[owner[nn] == k])
    return [(np.concatenate([comp] + extra[k]), prim, iou) for k, (comp, prim, iou) in enumerate(big)]


@dataclasses.dataclass(frozen=True)
class Decomposition:
    """Result of :func:`fit_primitives`.

    Attributes:
        primitives: the fitted primitives (object frame), largest part first.
        ious: intersection over union of each primitive with its voxels.
        labels: ``(nx, ny, nz)`` int voxel labels, ``-1`` outside, ``k`` for
            the voxels of part ``k`` (parts with a primitive come first, in the
            order of ``primitives``; parts smaller than ``min_voxels`` follow).
        grid: the solid voxel grid.
        n_parts: number of labelled parts (>= len(primitives)).
    """

    primitives: tuple[Primitive, ...]
    ious: tuple[float, ...]
    labels: np.ndarray
    grid: VoxelGrid
    n_parts: int


def fit_primitives(
    mesh: trimesh.Trimesh,
    *,
    resolution: int = 64,
    min_iou: float = 0.85,
    max_depth: int = 6,
    n_cuts: int = 4,
    min_voxels: int = 8,
    absorb_fraction: float = 0.01,
) -> Decomposition:
    """Decompose a closed mesh into boxes, cylinders and spheres automatically.

    Algorithm (greedy, top-down): voxelise the solid (``resolution`` voxels
    along the longest side); split into connected components; fit each part
    with :func:`fit_primitive`; accept the fit when its IoU is at least
    ``min_iou``; otherwise cut the part by a plane perpendicular to one of the
    candidate axes (object and principal axes), or by two parallel planes (a
    slab, for a part through the middle of another), at the ``n_cuts``
    layers per axis where the cross-section jumps most (where primitives
    join, :func:`_junction_cuts`), chosen to minimise the total
    symmetric-difference volume of the best fits of the pieces' components,
    and recurse. Finally, pairs of parts that one primitive matches with IoU
    ``>= min_iou`` are merged (:func:`_merge`). A cut that does not lower the misfit, or depth
    ``max_depth``, ends the recursion with the part's best primitive.

    Args:
        mesh: closed triangle mesh in the object frame.
        resolution: voxels along the longest bounding-box side.
        min_iou: accept a primitive matching its part this well.
        max_depth: maximum number of nested cuts.
        n_cuts: candidate cut positions per axis.
        min_voxels: parts with fewer voxels get no primitive.
        absorb_fraction: parts holding less than this fraction of all voxels
            (slivers of a noisy surface) join the nearest larger part's
            voxels and get no primitive of their own.

    Returns:
        A :class:`Decomposition`.

    >>> import trimesh
    >>> d = fit_primitives(trimesh.creation.box((0.2, 0.1, 0.05)), resolution=32)
    >>> [p.kind for p in d.primitives]
    ['box']
    """
    if resolution < 8:
        raise InputError(f"resolution: expected >= 8 voxels along the longest side, got {resolution}")
    if not 0.0 < min_iou <= 1.0:
        raise InputError(f"min_iou: expected an IoU in (0, 1], got {min_iou}")
    pitch = float(np.max(mesh.extents)) / resolution
    grid = voxelize_solid(mesh, pitch)
    idx_all = np.argwhere(grid.occ)
    if len(idx_all) == 0:
        raise InputError("mesh: the voxelised solid is empty (is the mesh closed and larger than a voxel?)")
    parts: list[tuple[np.ndarray, Primitive | None, float]] = []

    def best_cut(comp: np.ndarray, p: np.ndarray):
        """The best single cut or pair of parallel cuts (a slab) at junction layers."""
        best = None
        for R in _frames(p):
            for ax in range(3):
                t = p @ R[:, ax]
                cuts = np.sort(_junction_cuts(t, pitch, n_cuts))
                options = [(c,) for c in cuts] + [(c1, c2) for i, c1 in enumerate(cuts) for c2 in cuts[i + 1 :]]
                for opt in options:
                    piece = np.searchsorted(np.asarray(opt), t)  # 0 .. len(opt)
                    sizes = np.bincount(piece, minlength=len(opt) + 1)
                    if np.any(sizes < min_voxels):
                        continue
                    val = sum(_misfit(comp[piece == k], grid, min_voxels) for k in range(len(opt) + 1))
                    if best is None or val < best[0] - 1e-9:
                        best = (val, piece, len(opt) + 1)
        return best

    def recurse(idx: np.ndarray, depth: int) -> None:
        for comp in _components(idx):
            if len(comp) < min_voxels:
                parts.append((comp, None, 0.0))
                continue
            p = grid.centers(comp)
            prim, iou = fit_primitive(p, pitch)
            if iou >= min_iou or depth >= max_depth or len(comp) < 4 * min_voxels:
                parts.append((comp, prim, iou))
                continue
            best = best_cut(comp, p)
            if best is None or (best[0] >= _misfit(comp, grid, min_voxels) * (1.0 - 1e-6) and depth >= _FREE_CUTS):
                parts.append((comp, prim, iou))
                continue
            for k in range(best[2]):
                recurse(comp[best[1] == k], depth + 1)

    recurse(idx_all, 0)
    parts = _absorb_small(parts, grid, absorb_fraction * len(idx_all))
    parts = _merge(parts, grid, min_iou)
    parts.sort(key=lambda t: (t[1] is None, -len(t[0])))
    labels = -np.ones(grid.occ.shape, dtype=np.int64)
    for k, (comp, _, _) in enumerate(parts):
        labels[tuple(comp.T)] = k
    prims = tuple(pr for _, pr, _ in parts if pr is not None)
    ious = tuple(f for _, pr, f in parts if pr is not None)
    return Decomposition(primitives=prims, ious=ious, labels=labels, grid=grid, n_parts=len(parts))


_FIT_CACHE: dict[tuple, Decomposition] = {}
_FIT_CACHE_SIZE = 64


def fit_primitives_cached(mesh: trimesh.Trimesh, *, resolution: int = 64, min_iou: float = 0.85) -> Decomposition:
    """:func:`fit_primitives` memoised on the mesh's SHA-256 and the settings (oldest entries dropped first)."""
    key = (mesh_sha256(mesh), int(resolution), float(min_iou))
    if key not in _FIT_CACHE:
        if len(_FIT_CACHE) >= _FIT_CACHE_SIZE:
            _FIT_CACHE.pop(next(iter(_FIT_CACHE)))
        _FIT_CACHE[key] = fit_primitives(mesh, resolution=resolution, min_iou=min_iou)
    return _FIT_CACHE[key]


def mesh_sha256(mesh: trimesh.Trimesh) -> str:
    """Hex SHA-256 of ``mesh.vertices`` (float64, C order) and ``mesh.faces`` (int64)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def _hull_volume(q: np.ndarray) -> float:
    """Volume of the convex hull of ``q (N, 3)`` (qhull); 0 for degenerate sets."""
    from scipy.spatial import ConvexHull, QhullError

    if len(q) < 4:
        return 0.0
    try:
        return float(ConvexHull(q).volume)
    except (QhullError, ValueError):
        return 0.0


def _solid_fraction(q: np.ndarray, grid: VoxelGrid) -> float:
    """Fraction of the grid points deeper than one voxel inside the convex hull of ``q`` that lie in the solid.

    1 for a convex piece; the one-voxel margin ignores the shell that surface
    noise and voxelisation leave between a hull and the solid.
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(q)
        eq = ConvexHull(q[hull.vertices][:: max(1, len(hull.vertices) // 400)]).equations  # <= ~400 hull points
    except (QhullError, ValueError):
        return 1.0
    lo = np.maximum(np.floor((q.min(0) - grid.origin) / grid.pitch).astype(int), 0)
    hi = np.minimum(np.ceil((q.max(0) - grid.origin) / grid.pitch).astype(int) + 1, np.array(grid.occ.shape))
    step = max(1, int(np.ceil((np.prod(hi - lo) / 40000.0) ** (1.0 / 3.0))))  # at most ~40k probe points
    ijk = np.stack(np.meshgrid(*[np.arange(a, b, step) for a, b in zip(lo, hi)], indexing="ij"), axis=-1).reshape(-1, 3)
    c = grid.centers(ijk)
    inside = np.max(c @ eq[:, :3].T + eq[:, 3], axis=1) <= -grid.pitch
    n_in = int(inside.sum())
    return 1.0 if n_in == 0 else float(grid.occ[tuple(ijk[inside].T)].mean())


def _convex_split(q: np.ndarray, vox: np.ndarray, grid: VoxelGrid, depth: int, *, min_solid: float, max_depth: int) -> list[np.ndarray]:
    """Split surface points ``q`` of one part (solid voxel centres ``vox``) until each piece is nearly convex.

    A piece is accepted when at least ``min_solid`` of the grid points inside
    its convex hull are solid (:func:`_solid_fraction`). Otherwise it is cut
    by the plane (candidate axes x junction layers and the median) that
    minimises the summed hull volumes of the two sides — a hierarchical
    approximate convex decomposition.
    """
    pitch = grid.pitch
    if depth >= max_depth or len(vox) < 16 or _solid_fraction(q, grid) >= min_solid:
        return [q]
    hv = _hull_volume(q)
    best = None
    for R in _frames(vox):
        for ax in range(3):
            tv, tq = vox @ R[:, ax], q @ R[:, ax]
            for c in np.concatenate([_junction_cuts(tv, pitch, 4), [np.median(tv)]]):
                lv, lq = tv < c, tq < c
                if min(lv.sum(), (~lv).sum()) < 8 or min(lq.sum(), (~lq).sum()) < 4:
                    continue
                cost = _hull_volume(q[lq]) + _hull_volume(q[~lq])
                if best is None or cost < best[0]:
                    best = (cost, lv, lq)
    if best is None or best[0] >= 0.98 * hv:
        return [q]
    _, lv, lq = best
    return _convex_split(q[lq], vox[lv], grid, depth + 1, min_solid=min_solid, max_depth=max_depth) + _convex_split(
        q[~lq], vox[~lv], grid, depth + 1, min_solid=min_solid, max_depth=max_depth
    )


def convex_parts_from_labels(
    mesh: trimesh.Trimesh, dec: Decomposition, *, n_samples: int = 20000, seed: int = 0, min_solid: float = 0.8, max_depth: int = 5
) -> list[trimesh.Trimesh]:
    """Convex collision parts of a mesh from a voxel split.

    Every mesh vertex and ``n_samples`` surface samples are assigned to the
    label of the nearest labelled voxel. A part whose points are far from
    convex (less than ``min_solid`` of its hull is solid, e.g. a noisy
    aeroplane the primitive fit kept whole) is split further by planes
    (:func:`_convex_split`). Each piece is the convex hull (qhull, through
    trimesh) of its points, so each surface point lies in the hull of its own
    piece and the union of pieces covers the surface.
    """
    from scipy.spatial import cKDTree

    pts, _ = trimesh.sample.sample_surface(mesh, n_samples, seed=seed)
    pts = np.concatenate([mesh.vertices, pts], axis=0)
    idx = np.argwhere(dec.labels >= 0)
    tree = cKDTree(dec.grid.centers(idx))
    _, nn = tree.query(pts)
    lab = dec.labels[tuple(idx[nn].T)]
    out = []
    for k in range(dec.n_parts):
        vox = dec.grid.centers(np.argwhere(dec.labels == k))
        for q in _convex_split(pts[lab == k], vox, dec.grid, 0, min_solid=min_solid, max_depth=max_depth):
            if _hull_volume(q) <= 0:
                continue  # degenerate (flat) point set: covered by the neighbours within tolerance
            out.append(trimesh.convex.convex_hull(q))
    return out
