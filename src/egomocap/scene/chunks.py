"""SfM of a long clip in overlapping chunks, merged into one model through the frames they share.

COLMAP's incremental mapper adjusts the whole model again each time it grows by a tenth, so its
time grows faster than the clip (session 20: three adjustments of a 600-frame model took 4 of
its 8 minutes; ``docs/decisions.md``, *Long clips*). Here the clip's features and matches are
made once, in one database (so the chunks share image ids and keypoints), and the frames are
mapped ``sfm.chunk_frames`` at a time (``colmap_sfm.map_chunks``): each chunk after the first is
registered into the model so far cut to the frames it shares with it (:meth:`ChunkMerger.seed`,
those frames held fixed), so it lands in the same world; its new frames and points are then
added (:func:`add_chunk`), a point seen through a keypoint that the model already holds
extending that point's track. A chunk whose shared frames the model lacks is mapped on its own
and moved onto the model by the similarity of the points both hold (:func:`align`). No bundle
adjustment spans more than one chunk. A chunk that cannot be aligned starts another model; the
caller keeps the largest, as it keeps COLMAP's largest.
"""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)
# a chunk's frames registered in the model so far, at least this many, before it is aligned to it
MIN_SHARED = 3


def chunk_ranges(T: int, size: int, overlap: int) -> list[tuple[int, int]]:
    """[start, end) of each chunk of ``T`` frames: ``size`` frames each, consecutive chunks
    sharing ``overlap``; a last chunk under half a chunk is joined to the one before. One chunk
    when ``size`` is 0 or the clip is no longer than 1.5 chunks."""
    if size <= 0 or T <= size + size // 2:
        return [(0, T)]
    if not 0 <= overlap < size // 2:
        raise ValueError(f"chunk overlap {overlap} must be under half the chunk ({size} frames)")
    step = size - overlap
    starts = list(range(0, T - overlap, step))
    ranges = [(s, min(s + size, T)) for s in starts]
    if len(ranges) > 1 and ranges[-1][1] - ranges[-1][0] < size // 2:
        ranges = ranges[:-2] + [(ranges[-2][0], T)]
    return ranges


# a chunk is aligned to the model so far by the 3D points both hold through the keypoints of
# their shared frames: a correspondence is an inlier within this fraction of its distance from
# the shared cameras; at least MIN_POINTS inliers and half of the correspondences are needed.
# (COLMAP's own alignment through reprojections samples three shared cameras, which a forward
# walk's few shared frames leave on one line: it found no similarity on a rendered walk.)
POINT_TOLERANCE = 0.03
MIN_POINTS = 30


def shared_points(chunk, merged) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 3D points of ``chunk`` and of ``merged`` observed through the same keypoint of a frame
    both registered: xyz in each [m, 3], and the shared frames' centres in ``merged`` [n, 3]."""
    pairs = set()
    centres = []
    for image_id, _ in merged.find_common_reg_image_ids(chunk):
        a, b = merged.image(image_id), chunk.image(image_id)
        centres.append(a.projection_center())
        pa = a.points2D
        for idx, p in enumerate(b.points2D):
            if p.has_point3D() and pa[idx].has_point3D():
                pairs.add((int(p.point3D_id), int(pa[idx].point3D_id)))
    pairs_ = sorted(pairs)
    src = np.array([chunk.point3D(i).xyz for i, _ in pairs_], float).reshape(-1, 3)
    tgt = np.array([merged.point3D(j).xyz for _, j in pairs_], float).reshape(-1, 3)
    return src, tgt, np.asarray(centres, float).reshape(-1, 3)


def align(chunk, merged):
    """The similarity (pycolmap.Sim3d) that moves ``chunk`` onto ``merged``, from the points both
    hold in their shared frames (``POINT_TOLERANCE``); None where they share fewer than
    ``MIN_SHARED`` registered frames or too few points agree."""
    import pycolmap

    if len(merged.find_common_reg_image_ids(chunk)) < MIN_SHARED:
        return None
    src, tgt, centres = shared_points(chunk, merged)
    if len(src) < MIN_POINTS:
        return None
    depth = np.linalg.norm(tgt[:, None] - centres[None], axis=-1).min(1)
    opts = pycolmap.RANSACOptions()
    opts.max_error = POINT_TOLERANCE * float(np.median(depth))
    opts.random_seed = 0
    found = pycolmap.estimate_sim3d_robust(src, tgt, opts)
    if found is None:
        return None
    sim = found["tgt_from_src"]
    moved = src * sim.scale @ np.asarray(sim.rotation.matrix()).T + np.asarray(sim.translation)
    inliers = np.linalg.norm(moved - tgt, axis=1) <= POINT_TOLERANCE * depth
    if inliers.sum() < max(MIN_POINTS, 0.5 * len(src)):
        return None
    return pycolmap.estimate_sim3d(src[inliers], tgt[inliers]) or sim


def add_chunk(merged, chunk, image_ids=None) -> tuple[int, int]:
    """Add ``chunk`` (already in ``merged``'s world) to ``merged``: its registered frames (those of
    ``image_ids`` only, where given) that ``merged`` lacks, with their poses, and its 3D points'
    observations in them. A point observed through a keypoint that a point of ``merged`` already
    holds, and within ``POINT_TOLERANCE`` of it, extends that point's track; any other becomes a
    new point where two frames see it. Returns (frames added, points added or extended)."""
    import pycolmap

    cam_id = next(iter(merged.cameras))
    keep = set(chunk.reg_image_ids()) if image_ids is None else set(image_ids) & set(chunk.reg_image_ids())
    new_images = 0
    for image_id in sorted(keep):
        if merged.exists_image(image_id) and merged.image(image_id).has_pose:
            continue
        im = chunk.image(image_id)
        xy = np.array([p.xy for p in im.points2D], float).reshape(-1, 2)
        merged.add_image_with_trivial_frame(pycolmap.Image(name=im.name, keypoints=xy, camera_id=cam_id,
                                                           image_id=image_id), im.cam_from_world())
        new_images += 1
    points = 0
    for pid in sorted(chunk.point3D_ids()):
        p = chunk.point3D(pid)
        free, held = [], set()
        for el in p.track.elements:
            if el.image_id not in keep:
                continue
            p2 = merged.image(el.image_id).points2D[el.point2D_idx]
            if p2.has_point3D():
                held.add(int(p2.point3D_id))
            else:
                free.append(pycolmap.TrackElement(el.image_id, el.point2D_idx))
        if not free:
            continue
        same = [h for h in sorted(held) if _agrees(merged, h, p.xyz, free[0].image_id)]
        if same:
            for el in free:
                merged.add_observation(same[0], el)
        elif len(free) >= 2:
            merged.add_point3D(p.xyz, pycolmap.Track(free), p.color)
        else:
            continue
        points += 1
    return new_images, points


def _agrees(merged, point3D_id: int, xyz, image_id: int) -> bool:
    """Whether ``xyz`` lies within ``POINT_TOLERANCE`` of the point's own position, relative to
    its distance from the camera of ``image_id``."""
    q = np.asarray(merged.point3D(point3D_id).xyz)
    depth = np.linalg.norm(q - merged.image(image_id).projection_center())
    return bool(np.linalg.norm(np.asarray(xyz) - q) <= POINT_TOLERANCE * depth)


def subset(model, image_ids):
    """A new model of ``model``'s frames ``image_ids`` (those it registered) and the points two of
    them see, their tracks cut to those frames: the start of the next chunk's mapping."""
    import pycolmap

    out = pycolmap.Reconstruction()
    for cam in model.cameras.values():
        out.add_camera_with_trivial_rig(cam)
    add_chunk(out, model, image_ids)
    return out


class ChunkMerger:
    """The chunks' models, in clip order, merged into as few models as the shared frames allow."""

    def __init__(self):
        self.done: list = []
        self.current = None

    def seed(self, image_ids):
        """The model so far cut to ``image_ids`` (the next chunk's shared frames), or None where it
        registered fewer than ``MIN_SHARED`` of them."""
        if self.current is None:
            return None
        ids = set(image_ids) & set(self.current.reg_image_ids())
        return subset(self.current, ids) if len(ids) >= MIN_SHARED else None

    def add(self, rec, seeded: bool) -> str:
        """Merge the next chunk's model; ``seeded``: mapped from :meth:`seed`'s model with its frames
        held, so already in this world. Returns what was done, for the log."""
        import pycolmap

        if rec is None or rec.num_reg_images() == 0:
            return "no model"
        if self.current is None:
            self.current = subset(rec, rec.reg_image_ids())
            return f"{rec.num_reg_images()} frames, the first model"
        shared = len(self.current.find_common_reg_image_ids(rec))
        anchored = seeded and shared >= MIN_SHARED  # already in this world: no similarity to find
        sim = None if anchored else align(rec, self.current)
        if sim is None and not anchored:
            self.done.append(self.current)
            self.current = subset(rec, rec.reg_image_ids())
            return f"{rec.num_reg_images()} frames; not aligned ({shared} shared frames): another model"
        moved = rec
        if sim is not None:
            moved = pycolmap.Reconstruction(rec)  # the caller's model stays as COLMAP gave it
            moved.transform(sim)
        added, points = add_chunk(self.current, moved)
        how = "continued from the shared frames" if sim is None else f"aligned (scale {sim.scale:.3f})"
        return f"{how}: {added} frames and {points} points added"

    def models(self) -> list:
        """The merged models, largest first."""
        out = self.done + ([self.current] if self.current is not None else [])
        for r in out:
            r.update_point_3d_errors()
        return sorted(out, key=lambda r: -r.num_reg_images())
