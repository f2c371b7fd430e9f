"""From segments to roof planes (ALGORITHM.md §6, made robust).

Every final segment gets a plane fit and one class of :data:`CLASSES`:

Every rule is in physical units (metres, m², degrees) or in units the mesh
itself shows (its median edge, the noise level measured on its segments);
none depends on the size of the largest plane or of the scene.

- ``ground``: near-horizontal, its lowest point within ``ground_max_height``
  of the lowest point of the segments of at least the minimum plane area
  (:func:`surface_z_range`), at least the minimum plane area, and touching
  the mesh border (terrain) or facing down (the floor of a closed model);
- ``object``: a raised part on the roof — a connected group of segments
  that are not ground, do not touch the mesh border, are bounded only by
  roof planes which they rise above, and together cover at most
  ``object_max_area`` (chimneys, water tanks, antennas).  An up-facing segment belongs to such a group only
  when it touches nothing but the group (a chimney's cap, a tank's lid) and is no larger than
  ``object_max_area`` (a flat roof touches nothing but walls too);
- ``roof``: faces up, tilted at most ``max_tilt_deg``, at least ``min_area``
  (and ``min_area_edge_factor`` x median edge², enough triangles for a
  plane, or fewer triangles that determine their plane well:
  ``small_plane_normal_error_deg``), a footprint ``min_width`` wide on average (on its
  outline where the mesh edges along its border say less; where it still is not, as part of
  the plane it joins: :func:`outline_widths`), with face normals that agree
  with its plane (area-weighted median angle at most
  ``max_normal_spread_deg``: two walls merged into one segment, or a tree
  crown, are no roof), an RMS distance to the plane of at most
  ``max_rms_sigmas`` noise levels (:func:`noise_level`) or
  ``max_rms_factor`` median edges (whichever is larger), never above ``max_rms``, and at least ``min_height_above_ground`` above the
  ground (cars are not roofs; a candidate of at least ``vehicle_max_area``, no vehicle, need only be
  ``ground_max_height`` above it); a candidate smaller than ``isolated_max_area``
  must share ``min_carrier_contact`` of its border with walls or other
  candidates (planar bits of a tree crown are bordered by the crown).
  :attr:`RoofPlanes.rules` tells which rules each segment passed;
- ``wall``: within ``90 - max_tilt_deg`` of vertical;
- ``other``: the rest (small fragments, downward-facing overhangs).

Adjacent roof segments that lie on one plane (normals within
``join_angle_deg``, or within ``join_error_sigmas`` standard errors of the two
normals) become one roof plane unless their joint fit implies a
step between them (:func:`_step`) of more than ``join_step_sigmas`` noise
levels or ``join_step_factor`` median edges: parallel planes at different
heights stay two planes.  A segment that spans two true planes stays one
plane: the evaluation must see that defect.

Per roof plane the attributes of :func:`plane_records`; per building the
count, areas and a roof-type guess from the planes' slopes, aspects and
adjacency (:func:`roof_type`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from functools import partial

import numba
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from rooftops.config import RoofConfig
from rooftops.core.mesh import Mesh
from rooftops.core.planes import (Moments, area_normal_sums, label_dot, normal_error_deg, plane_fit, robust_planes, weighted_median,
                                   well_determined)
from rooftops.core.topology import face_components, region_boundaries, region_z_range
from rooftops.roofs.outline import boundary_loops, plane_outline
from rooftops.roofs.rooftype import ROOF_TYPES, aspect_deg, roof_type

CLASSES = ("roof", "wall", "ground", "object", "other")
ROOF, WALL, GROUND, OBJECT, OTHER = range(len(CLASSES))


@dataclass
class SegmentPlanes:
    """Area-weighted plane fit of every segment (local frame).

    area (k,) 3D area, normal (k, 3) unit, facing the faces, centre (k, 3),
    offset (k,) with normal . x = offset, rms (k,) RMS distance of the faces,
    spread (k,) degrees: the area-weighted median angle between the face
    normals and the plane's (a few degrees on a noisy plane, whatever strip of
    a neighbour's faces it holds; 45 for two perpendicular walls in one segment),
    moments the segments' :class:`~rooftops.core.planes.Moments`, count (k,) their faces
    """

    area: np.ndarray
    normal: np.ndarray
    centre: np.ndarray
    offset: np.ndarray
    rms: np.ndarray
    spread: np.ndarray
    moments: Moments
    count: np.ndarray


def segment_planes(mesh: Mesh, labels: np.ndarray, *, normals: np.ndarray | None = None) -> SegmentPlanes:
    """Plane fit of each label 0..k-1 of ``labels`` (m,) over the faces of ``mesh``.

    normals : (m, 3) face normals that orient the planes (and give the
        spread); the geometric ones if None.
    """
    label = np.asarray(labels)
    if label.shape != (len(mesh.faces),):
        raise ValueError(f"segment_planes: labels must be ({len(mesh.faces)},), got {label.shape}")
    normals = mesh.face_normals if normals is None else normals
    return _fit_planes(label, mesh.face_moments, normals, mesh.face_areas)


def _fit_planes(label, face_moments: Moments, normals, areas) -> SegmentPlanes:
    k = int(label.max()) + 1
    mom = face_moments.reduce(label, k)
    normal, centre, rms = plane_fit(mom.area, mom.first, mom.second)
    facing = area_normal_sums(label, k, areas, normals)
    normal[np.einsum("ij,ij->i", normal, facing) < 0] *= -1
    angle = np.degrees(np.arccos(np.clip(label_dot(normals, normal, label), -1.0, 1.0)))
    spread = weighted_median(angle, areas, label, k)
    return SegmentPlanes(mom.area, normal, centre, np.einsum("ij,ij->i", normal, centre), rms, spread, mom,
                         np.bincount(label, minlength=k))


@dataclass
class Adjacency:
    """Segment adjacency over manifold edges: pairs i < j (p,), (p,), shared
    boundary length (p,), mean height of the shared boundary (p,); and per
    segment (k,) whether it touches the mesh border, and the perimeter of its
    footprint (its border edges' horizontal lengths)."""

    i: np.ndarray
    j: np.ndarray
    length: np.ndarray
    height: np.ndarray
    border: np.ndarray
    perimeter: np.ndarray

    def matrix(self, k: int, keep: np.ndarray | None = None) -> sp.csr_matrix:
        """Symmetric (k, k) adjacency, optionally only pairs ``keep`` (p,) bool."""
        i, j = (self.i, self.j) if keep is None else (self.i[keep], self.j[keep])
        data = np.ones(2 * len(i), dtype=bool)
        return sp.csr_matrix((data, (np.r_[i, j], np.r_[j, i])), shape=(k, k))


def segment_adjacency(mesh: Mesh, labels: np.ndarray) -> Adjacency:
    """Adjacency of the segments ``labels`` (m,) 0..k-1 of ``mesh``'s faces."""
    label = np.asarray(labels)
    k = int(label.max()) + 1
    topo = mesh.topology
    e = topo.edges
    plan = _plan_lengths(mesh.vertices, e)  # horizontal edge lengths
    i, j, length, zsum, zcount, perimeter = region_boundaries(label, topo, mesh.vertices[:, 2:3], mesh.edge_lengths,
                                                              perimeter_lengths=plan)
    border = _on_border(label, k, topo.edge_count, topo.face_edges)
    return Adjacency(i, j, length, zsum[:, 0] / np.maximum(zcount, 1), border, perimeter)


@numba.njit(cache=True, nogil=True, parallel=True)
def _plan_lengths(vertices, edges):
    """(e,) the horizontal lengths of edges (e, 2) of vertices (n, 3)."""
    out = np.empty(len(edges))
    for i in numba.prange(len(edges)):
        a, b = edges[i, 0], edges[i, 1]
        out[i] = math.hypot(vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1])
    return out


@numba.njit(cache=True, nogil=True)
def _on_border(label, k, edge_count, face_edges):
    """(k,) bool: whether a segment has a face on the mesh boundary (an edge of one face)."""
    border = np.zeros(k, dtype=np.bool_)
    for f in range(len(label)):
        if edge_count[face_edges[f, 0]] == 1 or edge_count[face_edges[f, 1]] == 1 or edge_count[face_edges[f, 2]] == 1:
            border[label[f]] = True
    return border


def surface_z_range(lowest, highest, area, min_area: float) -> tuple[float, float]:
    """(lowest, highest) height of the surface that the ground rule measures from: the lowest
    point of the segments of at least ``min_area`` (``lowest``, ``highest``, ``area`` (k,) per
    segment, of a segmentation of every face), so
    that a spike of a few faces a metre below the ground (a reconstruction outlier) does not
    lift the real ground out of the ``ground_max_height`` band (the demo's dormer tile: a
    spike at -1.33 m left the ground unclassed and a car roof 1.4 m up passed the height
    rule); the mesh's lowest point where no segment is that large."""
    large = area >= min_area
    zmin = float(lowest[large].min()) if large.any() else float(lowest.min())
    return zmin, float(highest.max())


def classify_segments(planes: SegmentPlanes, adj: Adjacency, z_range, scale: float, config: RoofConfig, lowest=None,
                      noise: float = 0.0, dominant: np.ndarray | None = None, width: np.ndarray | None = None):
    """Class (k,) of every segment, indices into :data:`CLASSES`, and the roof rules.

    lowest : (k,) the lowest point of every segment (default its centre's height)
    noise  : the mesh's noise level (:func:`noise_level`)
    dominant : (k, 3) the segments' dominant normals (:func:`noise_level`): a
        segment faces up, and is no wall, only when both its plane and its
        dominant normal do (the least-squares plane of a noisy 1 m parapet strip
        leans 10-15° off vertical through the bent faces at its foot; a tree
        crown's side may have a mode that is less steep than its plane)
    width : (k,) the footprints' mean widths (m); default :func:`footprint_widths`
        (:func:`outline_widths` measures them without the edges' zigzag)

    Returns ``(classes, rules)``: ``rules`` maps each roof rule's name to a
    (k,) bool array, True where the segment passes it (a roof passes all).
    """
    k = len(planes.area)
    nz = planes.normal[:, 2]
    if dominant is not None:  # the steeper of the two normals
        dz = dominant[:, 2] * np.sign(np.einsum("ij,ij->i", dominant, planes.normal))
        nz = np.where(np.abs(dz) < np.abs(nz), dz, nz)
    zmin, zmax = z_range
    cls = np.full(k, OTHER, dtype=np.int64)
    up = nz >= np.cos(np.radians(config.max_tilt_deg))
    cls[np.abs(nz) < np.cos(np.radians(config.max_tilt_deg))] = WALL
    big = planes.area >= max(config.min_area, config.min_area_edge_factor * scale**2)
    small = (planes.area >= config.min_area) & ~big
    if small.any():
        # fewer triangles than that, but enough to determine the plane (floor: 0.1 edge, as the merging's)
        at = np.flatnonzero(small)
        mom = planes.moments
        big[at] = well_determined(planes.count[at], mom.area[at], mom.first[at], mom.second[at], planes.rms[at],
                                  0.1 * scale, config.small_plane_normal_error_deg)
    low = (planes.centre[:, 2] if lowest is None else lowest) - zmin <= config.ground_max_height
    level = np.abs(nz) >= np.cos(np.radians(config.ground_max_tilt_deg))
    ground = level & low & big & (adj.border | (nz < 0))
    cls[ground] = GROUND
    # the footprint's mean width: a parapet's inner wall with its cap, fitted as a 76° plane,
    # is 0.6 m wide in 3D and 0.15 m on the ground
    if width is None:
        width = footprint_widths(planes, adj)
    wide = width >= config.min_width
    planar = planes.spread <= config.max_normal_spread_deg
    ground_z = np.average(planes.centre[ground, 2], weights=planes.area[ground]) if ground.any() else zmin
    height = planes.centre[:, 2] - ground_z
    # vehicles are small: a large candidate need only stand clear of the ground
    raised = (height >= config.min_height_above_ground) | (
        (planes.area >= config.vehicle_max_area) & (height >= config.ground_max_height))
    # planarity against the mesh's noise level (a tree crown's facets are metres off a plane)
    flat = planes.rms <= planarity_tolerance(config.max_rms_sigmas, config.max_rms_factor, config.max_rms, noise, scale)
    rules = {"faces up": up, "area": big, "width": wide, "normal spread": planar, "planarity": flat, "height": raised,
             "not ground": ~ground}
    roof = np.logical_and.reduce(list(rules.values()))
    # small candidates bordered mostly by neither planar walls nor other candidates that stand
    # on walls (tree crowns) are no roofs
    carried = np.ones(k, dtype=bool)
    if roof.any():
        small = planes.area < config.isolated_max_area
        wall = (cls == WALL) & flat
        carrier = _grounded(roof, small, wall, adj, k, config.min_carrier_contact) | wall
        contact = (np.bincount(adj.i, adj.length * carrier[adj.j], minlength=k)
                   + np.bincount(adj.j, adj.length * carrier[adj.i], minlength=k))
        inner = np.bincount(adj.i, adj.length, minlength=k) + np.bincount(adj.j, adj.length, minlength=k)
        carried = (contact >= config.min_carrier_contact * np.maximum(inner, 1e-12)) | ~small
        roof &= carried
    rules["carried"] = carried
    cls[roof] = ROOF
    objects = _roof_objects(cls, planes, adj, config)
    cls[objects] = OBJECT
    return cls, rules


def _grounded(candidate: np.ndarray, small: np.ndarray, wall: np.ndarray, adj: Adjacency, k: int,
              share: float) -> np.ndarray:
    """(k,) bool: the roof candidates whose group stands on walls.

    candidate, small, wall : (k,) bool per segment.  A group is a connected set of
    adjacent candidates.  A group of ``small`` candidates alone stands when at least
    ``share`` of its outer border (with the segments outside it) is on ``wall``
    segments (planar walls); a group holding a candidate that is not small stands anyway.  The facets of a tree crown
    that pass as planes border each other and the crown's rough rest, which no
    rule takes as a wall; the slopes of a garage or a dormer meet walls along their
    eaves and gable ends.
    """
    _, grp = connected_components(adj.matrix(k, candidate[adj.i] & candidate[adj.j]), directed=False)
    g = int(grp.max()) + 1
    on_wall = np.zeros(g)
    outer = np.zeros(g)
    for a, b in ((adj.i, adj.j), (adj.j, adj.i)):
        out = candidate[a] & ~(candidate[b] & (grp[b] == grp[a]))
        np.add.at(outer, grp[a[out]], adj.length[out])
        np.add.at(on_wall, grp[a[out & wall[b]]], adj.length[out & wall[b]])
    large = np.bincount(grp, weights=candidate & ~small, minlength=g) > 0
    stands = large | (on_wall >= share * np.maximum(outer, 1e-12))
    return candidate & stands[grp]


def _roof_objects(cls: np.ndarray, planes: SegmentPlanes, adj: Adjacency, config: RoofConfig) -> np.ndarray:
    """(k,) bool: segments of raised parts bounded only by roof planes."""
    k = len(cls)
    roof = cls == ROOF
    part = (cls != GROUND) & ~adj.border & ~roof
    # up-facing "roof" segments join a part group when they touch only parts (caps, lids) and
    # are no larger than an object (a flat roof whose walls are all it touches is no lid)
    touches_non_part = np.zeros(k, dtype=bool)
    for a, b in ((adj.i, adj.j), (adj.j, adj.i)):
        touches_non_part[a[~part[b]]] = True
    part |= roof & ~touches_non_part & ~adj.border & (planes.area <= config.object_max_area)
    if not part.any():
        return part
    inner = part[adj.i] & part[adj.j]
    _, comp = connected_components(adj.matrix(k, inner), directed=False)
    comp = np.where(part, comp, -1)
    n = int(comp.max()) + 1
    area = np.bincount(comp[part], weights=planes.area[part], minlength=n)
    # contacts of each group with segments outside it: only roof planes, and
    # each below the centroid of the group's segment that makes it (a chimney
    # stands on the roof; a dormer's walls carry roof planes on top)
    ok = np.ones(n, dtype=bool)
    base_len = np.zeros(n)
    for a, b in ((adj.i, adj.j), (adj.j, adj.i)):
        outside = (comp[a] >= 0) & (comp[b] != comp[a])
        g = comp[a[outside]]
        bad = ~roof[b[outside]] | (adj.height[outside] >= planes.centre[a[outside], 2])
        ok[g[bad]] = False
        np.add.at(base_len, g, adj.length[outside])
    ok &= (base_len > 0) & (area <= config.object_max_area)
    return part & ok[np.maximum(comp, 0)]


def planarity_tolerance(rms_sigmas: float, rms_factor: float, rms_max: float, noise: float, scale: float) -> float:
    """The planarity rule's distance (m): ``rms_sigmas`` noise levels or ``rms_factor`` median
    edges (``scale``), whichever is larger, never above ``rms_max``."""
    return min(max(rms_sigmas * noise, rms_factor * scale), rms_max)


def release_off_plane(mesh: Mesh, labels: np.ndarray, normals: np.ndarray | None = None, *,
                      angle_deg: float = 30.0, sigmas: float = 3.0, spread_deg: float = 20.0,
                      min_share: float = 0.35, min_area_edges: float = 4.0,
                      planarity: tuple[float, float, float] | None = None) -> np.ndarray:
    """Labels (m,) 0..k'-1 where the faces that lie off their segment's plane and
    face away from it have left it, as segments of their own.

    labels  : (m,) segment per face, 0..k-1; normals : (m, 3) face normals
        (filtered on noisy meshes), the geometric ones if None.

    A segment whose robust plane (:func:`rooftops.core.planes.robust_planes`:
    faces within ``spread_deg`` of the dominant normal and 3 noise levels of
    the plane) holds ``min_share`` of its area keeps the faces that are within
    ``sigmas`` noise levels of that plane or face it within ``angle_deg``.
    The others, connected within the segment, leave when they cover
    ``min_area_edges`` median edges² (a speckle of a few faces stays: it
    hardly moves the plane, and a hole would lengthen the border that the
    width rule measures): a strip of wall, or the cheek of a small dormer, that the
    merging gave to a roof slope is not part of that slope (with it, the
    slope's RMS distance fails the planarity rule, and the slope is lost).
    They leave as one new segment per piece of one orientation (neighbours
    whose normals agree within ``angle_deg``): the four walls of a box on a
    flat roof become four walls, which carry its top, not one crumpled
    segment that no rule can call anything.  ``min_share`` is 0.35, not a
    half, because such a box's 1 m walls can outweigh its top (Berlin
    223c804e at 25 cm edges: a 14 m² top in a 33 m² segment); the tree
    crowns of the ``street`` preset hold 12-31 % (clean and at 3 cm noise), and what
    a crown would keep still has to be carried by walls or roofs
    (``min_carrier_contact``).
    The noise level is the segments' robust one with a floor of a tenth of
    the median edge.  ``planarity`` = (sigmas, edge factor, cap), the
    planarity rule's tolerance (``max_rms_sigmas`` noise levels or
    ``max_rms_factor`` edges, at most ``max_rms``): faces farther than it
    leave whichever way they face (a parapet's cap, a coarse mesh's strip of
    faces too narrow for the merging's split to take it out), and those
    leave however small their piece (a dormer slope that kept 0.06 m² of the
    main roof 1.2 m off its plane had an RMS distance of 15 cm).
    Old segments keep their ids; new ones follow.
    """
    label = np.asarray(labels)
    normals = mesh.face_normals if normals is None else normals
    if angle_deg <= 0 or len(label) == 0:
        return label
    k = int(label.max()) + 1
    centre = mesh.face_centres
    floor = 0.1 * mesh.median_edge_length
    normal, offset, _, _, share, sigma = robust_planes(label, k, mesh.face_moments, normals, centre, spread_deg,
                                                       floor=floor)
    # segments without a dominant plane from their mean normal: again from their largest
    # normal mode (a dormer slope and its walls, about as large, in one segment: the mean
    # shift from the mean normal settles on the bent faces between them)
    retry = np.flatnonzero(share < min_share)
    if len(retry):
        again = np.full(k, -1)
        again[retry] = np.arange(len(retry))
        at = np.flatnonzero(again[label] >= 0)
        sub = Moments.of_packed(mesh.face_moments.packed()[:, at])
        n2, o2, _, _, s2, _ = robust_planes(again[label[at]], len(retry), sub, normals[at], centre[at], spread_deg,
                                            sigma=sigma, floor=floor, start="mode")
        better = s2 > share[retry]
        normal[retry[better]], offset[retry[better]], share[retry[better]] = n2[better], o2[better], s2[better]
    dist = label_dot(centre, normal, label, offset)
    facing = label_dot(normals, normal, label)
    away = facing < np.cos(np.radians(angle_deg))
    far = np.zeros(len(label), dtype=bool)
    if planarity is not None:
        far = np.abs(dist) > planarity_tolerance(*planarity, sigma, mesh.median_edge_length)
        away |= far
    off = (share >= min_share)[label] & (np.abs(dist) > sigmas * np.hypot(sigma, floor)) & away
    if not off.any():
        return label
    nb = mesh.topology.neighbour
    piece = face_components(nb, np.where(off, label, -1))[off]
    area = np.bincount(piece, weights=mesh.face_areas[off])
    # a speckle stays unless it is beyond the planarity tolerance: 0.06 m² of the main roof
    # 1.2 m off a 3 m² dormer slope alone make its RMS distance 15 cm
    big = (area >= min_area_edges * mesh.median_edge_length**2)[piece] | far[off]
    if not big.any():
        return label
    moved = np.flatnonzero(off)[big]
    # ... in pieces of one orientation: the walls of a box that a flat roof took in
    # become walls, not one crumpled segment that no rule can call anything
    joins = np.zeros(nb.shape, dtype=bool)
    joins[moved] = np.einsum("ik,ijk->ij", normals[moved], normals.take(np.maximum(nb[moved], 0), axis=0)) >= np.cos(
        np.radians(angle_deg))
    group = np.full(len(label), -1, dtype=np.int64)
    group[moved] = label[moved]
    out = label.copy()
    out[moved] = k + face_components(nb, group, joins)[moved]
    return out


def footprint_widths(planes: SegmentPlanes, adj: Adjacency) -> np.ndarray:
    """Mean footprint widths 2A/P (k,) (m): the segments' areas and mesh-edge perimeters
    projected on the ground (:func:`outline_widths` measures them on outlines)."""
    return 2.0 * planes.area * np.abs(planes.normal[:, 2]) / np.maximum(adj.perimeter, 1e-12)


def outline_widths(mesh: Mesh, labels: np.ndarray, which: np.ndarray, planes: SegmentPlanes,
                   tolerance: float, min_part: float) -> np.ndarray:
    """Mean footprint widths 2A/P (m) of segments ``which`` (w,) of ``labels`` (m,),
    measured on their outlines (:func:`~rooftops.roofs.outline.plane_outline`,
    simplified to ``tolerance``, parts under ``min_part`` m² dropped) projected on the ground, not on the mesh edges
    along their borders: a border of mesh edges zigzags and is a fifth to a half
    longer than the line it follows (a fresh clone's demo dormer: a 3.1 m² slope,
    0.75 m wide, measured 0.48 m on its 10.6 m of mesh edges at 14 cm edges and
    0.64 m on its 7.1 m outline).  A segment without a closed outline gets 0."""
    keep = np.full(len(planes.area), -1, dtype=np.int64)
    keep[which] = which
    loops = boundary_loops(mesh.faces, keep[labels], mesh.topology)
    out = np.zeros(len(which))
    for n, s in enumerate(which):
        if int(s) not in loops:
            continue
        polygons, area = plane_outline([mesh.vertices[r] for r in loops[int(s)]], planes.normal[s], planes.centre[s],
                                       tolerance, min_part, keep_largest=False)
        rings = [ring for outer, holes in polygons for ring in (outer, *holes)]
        perimeter = sum(float(np.hypot(*(np.roll(r[:, :2], -1, axis=0) - r[:, :2]).T).sum()) for r in rings)
        out[n] = 2.0 * area * abs(planes.normal[s, 2]) / perimeter if perimeter > 0 else 0.0
    return out


def _joined_widths(mesh, label, width, narrow, classify, seg, adj, scale, config, noise, tolerance, min_part):
    """Footprint widths (k,) where each ``narrow`` segment (fails the width rule alone)
    that joins other roof candidates (:func:`join_planes`, the width rule lifted for the
    narrow ones) takes the width of the joined plane's outline (:func:`outline_widths`)."""
    lifted = width.copy()
    lifted[narrow] = np.inf
    cls, _ = classify(width=lifted)
    plane = join_planes(cls, seg, adj, scale, config, noise)
    members = np.bincount(plane[plane >= 0], minlength=int(plane.max()) + 1)
    joined = np.unique(plane[narrow & (plane >= 0)])
    joined = joined[members[joined] > 1]
    if not len(joined):
        return width
    which = np.full(len(members), -1, dtype=np.int64)
    which[joined] = np.arange(len(joined))
    union = np.where(plane >= 0, which[np.maximum(plane, 0)], -1)
    union = np.where(union >= 0, union, len(joined))[label]  # the rest: one more label
    widths = outline_widths(mesh, union, np.arange(len(joined)), segment_planes(mesh, union), tolerance, min_part)
    out = width.copy()
    at = narrow & (plane >= 0)
    at[at] = which[plane[at]] >= 0
    out[at] = widths[which[plane[at]]]
    return out


def noise_level(mesh: Mesh, labels: np.ndarray, normals: np.ndarray, angle_deg: float) -> tuple[float, np.ndarray]:
    """The mesh's noise level and the segments' dominant normals (k, 3).

    The noise level is the median over the segments of the faces' median
    absolute deviation from their robust plane, x 1.4826
    (:func:`rooftops.core.planes.robust_planes`); segments that are no planes
    (tree crowns) do not count.  The dominant normal is the mode of a
    segment's face normals (mean shift), which the bent faces along its border
    do not tilt as they tilt the least-squares plane."""
    k = int(labels.max()) + 1
    centres = mesh.face_centres
    dominant, _, _, _, _, sigma = robust_planes(labels, k, mesh.face_moments, normals, centres, angle_deg, iterations=0)
    return float(sigma), dominant


def join_planes(cls: np.ndarray, planes: SegmentPlanes, adj: Adjacency, scale: float, config: RoofConfig,
                noise: float = 0.0) -> np.ndarray:
    """Roof-plane id (k,) per segment (-1 off roof planes), 0..p-1 by decreasing area.

    Adjacent roof segments are joined greedily, most parallel pair first,
    while the joined plane stays within the angle and RMS tolerances.  The
    angle tolerance is ``join_angle_deg`` or ``join_error_sigmas`` standard
    errors of the two normals (:func:`~rooftops.core.planes.normal_error_deg`,
    noise their RMS with a floor of 0.1 edge), whichever is larger, at most
    ``join_max_angle_deg``: the normals of a few dozen noisy faces, or of a
    narrow strip, are not known to 4°.
    """
    k = len(cls)
    roof = cls == ROOF
    parent = np.arange(k)

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    mom = planes.moments
    area, first, second = mom.area.copy(), mom.first.copy(), mom.second.copy()
    normal, rms = planes.normal.copy(), planes.rms.copy()
    count = planes.count.astype(float)
    floor = 0.1 * scale
    error = normal_error_deg(area, first, second, count, np.hypot(rms, floor))
    cand = roof[adj.i] & roof[adj.j]
    pi, pj = adj.i[cand], adj.j[cand]
    cos = np.abs(np.einsum("ij,ij->i", normal[pi], normal[pj]))
    max_step = max(config.join_step_sigmas * noise, config.join_step_factor * scale)

    def limit(a, b) -> float:
        angle = max(config.join_angle_deg, min(config.join_error_sigmas * np.hypot(error[a], error[b]),
                                               config.join_max_angle_deg))
        return np.cos(np.radians(angle))

    for t in np.argsort(-cos, kind="stable"):
        a, b = find(pi[t]), find(pj[t])
        if a == b or abs(normal[a] @ normal[b]) < limit(a, b):
            continue
        n_ab, _, rms_ab = plane_fit(area[a] + area[b], first[a] + first[b], second[a] + second[b])
        if _step(area[a], area[b], rms[a], rms[b], rms_ab) > max_step:
            continue
        if _level_step(area[a], area[b], first[a], first[b], normal[a], normal[b],
                       np.hypot(error[a], error[b]) * config.join_error_sigmas) > max_step:
            continue
        parent[b] = a
        area[a] += area[b]
        first[a] += first[b]
        second[a] += second[b]
        count[a] += count[b]
        normal[a] = n_ab if n_ab @ normal[a] >= 0 else -n_ab
        rms[a] = rms_ab
        error[a] = normal_error_deg(area[a], first[a], second[a], count[a], np.hypot(rms_ab, floor))
    root = np.array([find(a) for a in range(k)])
    ids = np.full(k, -1, dtype=np.int64)
    roots = np.unique(root[roof])
    # number planes by decreasing area (ties by lowest segment id)
    order = roots[np.lexsort((roots, -area[roots]))]
    rank = np.full(k, -1, dtype=np.int64)
    rank[order] = np.arange(len(order))
    ids[roof] = rank[root[roof]]
    return ids


def _level_step(area_a, area_b, first_a, first_b, normal_a, normal_b, slack_deg) -> float:
    """The offset between two near-parallel planes along their mean normal, at their centroids,
    less what a tilt of ``slack_deg`` (the normals' uncertainty) explains over the
    centroids' distance across it.

    The joint fit of :func:`_step` tilts through two levels of a step that are apart
    sideways as well (two flat roofs 40 cm apart, one beside the other), and implies a
    step of half the true one; the levels' own centroids do not tilt.
    """
    n = area_a * normal_a + area_b * (normal_b if normal_a @ normal_b >= 0 else -normal_b)
    n = n / max(float(np.linalg.norm(n)), 1e-300)
    d = first_b / max(area_b, 1e-300) - first_a / max(area_a, 1e-300)
    along = abs(float(n @ d))
    across = float(np.linalg.norm(d - (n @ d) * n))
    return along - across * np.tan(np.radians(min(slack_deg, 89.0)))


def _step(area_a, area_b, rms_a, rms_b, rms_ab) -> float:
    """The offset between two parallel planes that their joint fit implies.

    Two planes of areas a, b (shares p, 1 - p) offset by s fit jointly with
    rms_ab² = (a rms_a² + b rms_b²) / (a + b) + p (1 - p) s²: solved for s.
    """
    total = max(area_a + area_b, 1e-300)
    p = area_a / total
    own = (area_a * rms_a**2 + area_b * rms_b**2) / total
    return float(np.sqrt(max(rms_ab**2 - own, 0.0) / max(p * (1.0 - p), 1e-12)))


@dataclass
class RoofPlanes:
    """Roof planes of a segmented mesh.

    segment_class : (k,) index into :data:`CLASSES` per segment
    segment_plane : (k,) roof-plane id per segment, -1 off roof planes
    segment_object: (k,) roof-object id per segment, -1 elsewhere
    planes        : per roof plane, the records of :func:`plane_records`
    objects       : per roof object: id, segments, faces, area, height range
    building      : roof-plane count, areas, heights, roof type
    rules         : roof rule name -> (k,) bool, True where a segment passes it
    """

    segment_class: np.ndarray
    segment_plane: np.ndarray
    segment_object: np.ndarray
    planes: list
    objects: list
    building: dict
    segment_outlines: dict
    rules: dict = field(default_factory=dict)


def find_roof_planes(
    mesh: Mesh,
    labels: np.ndarray,
    *,
    normals: np.ndarray | None = None,
    offset: np.ndarray | None = None,
    max_tilt_deg: float = 80.0,
    min_area: float = 1.0,
    min_area_edge_factor: float = 20.0,
    small_plane_normal_error_deg: float = 3.0,
    ground_max_height: float = 1.0,
    ground_max_tilt_deg: float = 10.0,
    min_width: float = 0.5,
    release_angle_deg: float = 30.0,
    release_sigmas: float = 3.0,
    max_normal_spread_deg: float = 20.0,
    max_rms_sigmas: float = 20.0,
    max_rms_factor: float = 0.25,
    max_rms: float = 0.3,
    min_height_above_ground: float = 2.0,
    vehicle_max_area: float = 15.0,
    isolated_max_area: float = 50.0,
    min_carrier_contact: float = 0.25,
    join_angle_deg: float = 4.0,
    join_error_sigmas: float = 3.0,
    join_max_angle_deg: float = 15.0,
    join_step_sigmas: float = 4.0,
    join_step_factor: float = 0.5,
    object_max_area: float = 30.0,
    outline_tolerance_factor: float = 1.5,
    flat_slope_deg: float = 5.0,
    type_angle_tolerance_deg: float = 15.0,
    north_deg: float = 0.0,
) -> RoofPlanes:
    """Classify segments ``labels`` (m,) 0..k-1 of a z-up mesh and describe its roof planes.

    mesh    : local coordinates; its ``median_edge_length`` is the unit of
        the scale-relative options
    normals : (m, 3) face normals (filtered on noisy meshes); geometric if None
    offset  : (3,) added to every output coordinate; default the local
        origin in the z-up world frame, ``mesh.rotation @ mesh.origin``
    The other options are those of :class:`~rooftops.config.RoofConfig`; ``release_*`` are
    :func:`release_off_plane`'s, which the caller applies to ``labels`` first.
    """
    options = locals()
    config = RoofConfig(**{f.name: options[f.name] for f in fields(RoofConfig)})
    label = np.asarray(labels)
    if label.shape != (len(mesh.faces),) or len(label) == 0:
        raise ValueError(f"find_roof_planes: labels must be ({len(mesh.faces)},), got {label.shape}")
    normals = mesh.face_normals if normals is None else normals
    offset = mesh.rotation @ mesh.origin if offset is None else np.asarray(offset, float)
    vertices, faces, topo, scale = mesh.vertices, mesh.faces, mesh.topology, mesh.median_edge_length
    k = int(label.max()) + 1
    seg = segment_planes(mesh, label, normals=normals)
    adj = segment_adjacency(mesh, label)
    lowest, highest = region_z_range(vertices, faces, label, k)
    z_range = surface_z_range(lowest, highest, seg.area, config.min_area)
    noise, dominant = noise_level(mesh, label, normals, config.max_normal_spread_deg)
    classify = partial(classify_segments, seg, adj, z_range, scale, config, lowest, noise, dominant)
    cls, rules = classify()
    tolerance = config.outline_tolerance_factor * scale
    # the width rule measures outlines without their parts under 20 median edges² (the area
    # rule's face-count part: a candidate that fails the width rule and is no larger has no
    # width); the outlines written out drop only parts under the smallest plane (min_area)
    min_part = config.min_area_edge_factor * scale**2

    def narrow_only(rules):
        return ~rules["width"] & np.logical_and.reduce([ok for r, ok in rules.items() if r not in ("width", "carried")])

    narrow = narrow_only(rules)
    if narrow.any():
        # the mesh edges' zigzag lengthens a border by a fifth to a half: candidates that
        # fail the width rule alone are measured again on their outlines ...
        width = footprint_widths(seg, adj)
        width[narrow] = outline_widths(mesh, label, np.flatnonzero(narrow), seg, tolerance, min_part)
        cls, rules = classify(width=width)
        narrow = narrow_only(rules)
        if narrow.any():
            # ... and where they still fail it, as part of the plane they join: a fragment
            # of a steep slope is no parapet cap
            width = _joined_widths(mesh, label, width, narrow, classify, seg, adj, scale, config, noise,
                                   tolerance, min_part)
            cls, rules = classify(width=width)
    plane_of_segment = join_planes(cls, seg, adj, scale, config, noise)
    face_plane = plane_of_segment[label]
    p = int(plane_of_segment.max()) + 1

    # roof objects: connected groups of object segments
    obj = cls == OBJECT
    _, comp = connected_components(adj.matrix(k, obj[adj.i] & obj[adj.j]), directed=False)
    _, obj_id = np.unique(np.where(obj, comp, -1), return_inverse=True)
    obj_id = np.where(obj, obj_id - (0 if obj.all() else 1), -1)

    planes = plane_records(mesh, face_plane, p, normals, tolerance, config.min_area, config, offset)
    adjacent = np.zeros((p, p), dtype=bool)
    pa, pb = plane_of_segment[adj.i], plane_of_segment[adj.j]
    both = (pa >= 0) & (pb >= 0) & (pa != pb)
    adjacent[pa[both], pb[both]] = adjacent[pb[both], pa[both]] = True
    for rec in planes:
        rec["adjacent"] = [int(x) for x in np.flatnonzero(adjacent[rec["id"]])]
        rec["segments"] = [int(x) for x in np.flatnonzero(plane_of_segment == rec["id"])]
    slope = np.array([r["slope_deg"] for r in planes])
    aspect = np.array([r["aspect_deg"] if r["aspect_deg"] is not None else 0.0 for r in planes])
    kind = roof_type(slope, aspect, adjacent, config)

    objects = []
    for o in range(int(obj_id.max()) + 1):
        members = np.flatnonzero(obj_id == o)
        in_obj = np.isin(label, members)
        zo = vertices[faces[in_obj].reshape(-1), 2] + offset[2]
        objects.append({
            "id": o, "segments": [int(x) for x in members], "faces": int(in_obj.sum()),
            "area": float(seg.area[members].sum()), "min_height": float(zo.min()), "max_height": float(zo.max()),
        })

    ground = cls == GROUND
    ground_z = float(np.average(seg.centre[ground, 2], weights=seg.area[ground])) + offset[2] if ground.any() else z_range[0] + offset[2]
    roof_area = float(sum(r["area"] for r in planes))
    building = {
        "roof_plane_count": p,
        "roof_area": roof_area,
        "roof_footprint_area": float(sum(r["footprint_area"] for r in planes)),
        "roof_type": kind,
        "roof_type_code": ROOF_TYPES[kind],
        "roof_objects": len(objects),
        "ground_height": ground_z,
        "eave_height": float(min((r["min_height"] for r in planes), default=ground_z)),
        "ridge_height": float(max((r["max_height"] for r in planes), default=ground_z)),
        "segment_classes": {c: int((cls == i).sum()) for i, c in enumerate(CLASSES)},
    }
    # outlines of the other classified segments (walls, objects) for CityJSON
    others = np.where(np.isin(cls, (WALL, OBJECT))[label], label, -1)
    outlines = {}
    loops = boundary_loops(faces, others, topo)
    for s, rings in loops.items():
        outlines[int(s)], _ = plane_outline([vertices[r] for r in rings], seg.normal[s], seg.centre[s], tolerance,
                                             config.min_area)
        outlines[int(s)] = [(o + offset, [h + offset for h in hs]) for o, hs in outlines[int(s)]]
    return RoofPlanes(cls, plane_of_segment, obj_id, planes, objects, building, outlines, rules)


def plane_records(mesh: Mesh, face_plane, p, normals, tolerance, min_part, config: RoofConfig, offset) -> list:
    """Attributes of roof planes 0..p-1 of faces labelled ``face_plane`` (m,).

    id, faces, area (3D: that of the outline polygons in the plane, which
    noise does not inflate as it does the faces' areas), mesh_area (sum of
    the faces' areas), footprint_area (horizontal projection),
    slope_deg, aspect_deg (None for flat planes), normal, offset
    (normal . x = offset, z-up world frame), rms, min/max height, centroid,
    and the outline: polygons ``{"outer": [[x, y, z], ...], "holes": [...]}``.
    """
    if p == 0:
        return []
    vertices, faces, topo, areas = mesh.vertices, mesh.faces, mesh.topology, mesh.face_areas
    on = face_plane >= 0
    fp = face_plane[on]
    fit = _fit_planes(fp, Moments.of_packed(mesh.face_moments.packed()[:, on]), normals[on], areas[on])
    normal, centre, rms, mesh_area = fit.normal, fit.centre, fit.rms, fit.area
    count = np.bincount(fp, minlength=p)
    zlo, zhi = region_z_range(vertices, faces, face_plane, p)
    slope = np.degrees(np.arccos(np.clip(normal[:, 2], -1.0, 1.0)))
    aspect = aspect_deg(normal, config.north_deg)
    world_centre = centre + offset
    loops = boundary_loops(faces, face_plane, topo)
    out = []
    for i in range(p):
        rings = loops.get(i, [])
        outline, area = plane_outline([vertices[r] for r in rings], normal[i], centre[i], tolerance, min_part)
        out.append({
            "id": i,
            "faces": int(count[i]),
            "area": area,
            "mesh_area": float(mesh_area[i]),
            "footprint_area": float(area * normal[i, 2]),
            "slope_deg": float(slope[i]),
            "aspect_deg": None if slope[i] <= config.flat_slope_deg else float(aspect[i]),
            "normal": [float(x) for x in normal[i]],
            "offset": float(normal[i] @ world_centre[i]),
            "rms": float(rms[i]),
            "min_height": float(zlo[i] + offset[2]),
            "max_height": float(zhi[i] + offset[2]),
            "centroid": [float(x) for x in world_centre[i]],
            "outline": [
                {"outer": (o + offset).tolist(), "holes": [(h + offset).tolist() for h in hs]} for o, hs in outline
            ],
        })
    return out
