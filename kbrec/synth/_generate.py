"""Synthetic scenes from a domain model, following the four published steps, with 3-D geometry.

1. Inclusion: each class slot enters a scene with its occurrence probability (further instances with the
   class's repetition probability).
2. Characterisation: every typical value is drawn from N(mean, sigma) truncated to the property's bounds
   (inverse-CDF sampling, so positive quantities stay positive).
3. Context creation: each relation of a present object to a present partner holds with its probability, and
   objects are placed so that it is true of the geometry (on: resting on the partner's top; near: within the
   context range; left/right/behind/front: beside the partner as seen from the nearest support border).
4. Context characterisation is the feature layer's job: edges and pairwise features are computed from the
   placed geometry by the same code that runs on real data.

Everything is vectorised over the scenes of a block; Python loops run over slots and relations only.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr, ndtri

from kbrec._random import RandomState, check_random_state
from kbrec.domain import DomainModel, TypicalProperty, TypicalValue
from kbrec.features import context_edges
from kbrec.geometry import Primitives, Supports, gap_axes, gap_from_axes, radius_along, rectangle_polygon, rotation_z, tilted_frames
from kbrec.scenes import SceneBatch
from kbrec.synth._plan import INVERSE, PRIORITY, Copula, GenerationPlan, ValueSpec, compile_plan, value_spec

__all__ = ["SceneGenerator", "SampledRelations", "generate_scenes", "truncated_normal", "value_quantiles"]

_MIN_EXTENT = 1e-3  # metres: no synthetic box is thinner than a millimetre (patches keep a zero normal extent)
_UP = np.array([0.0, 0.0, 1.0])
_THINNER = 0.98  # a box's thickness at most this share of its width: its biggest face is unambiguous


def truncated_normal(rng: np.random.Generator, mean: float, std: float, lo: float, hi: float, size: int, *,
                     u: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Draws from N(mean, std) truncated to [lo, hi] by inverse-CDF sampling (std = 0 gives the clipped mean);
    ``u``: the uniform draws to use (a copula's), else fresh ones."""
    if std <= 0:
        return np.full(size, float(np.clip(mean, lo, hi)))
    a, b = ndtr((lo - mean) / std), ndtr((hi - mean) / std)
    u = rng.random(size) if u is None else u
    return np.clip(mean + std * ndtri(np.clip(a + u * (b - a), 1e-300, 1 - 1e-16)), lo, hi)


def sample_value(rng: np.random.Generator, spec: ValueSpec, size: int, *,
                 u: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Draws of one typical value: truncated normal, or truncated log-normal where the axiom gives an exact geometric
    deviation (the logarithm is normal around ``log(mean)``, truncated to the logarithms of the bounds); censored at
    the bounds instead of truncated for a value estimated from data (see ``ValueSpec``). ``u``: the uniform draws
    to transform (a copula's, for values drawn jointly), else fresh ones. A value with ``quantiles`` is drawn from
    them."""
    if spec.quantiles is not None:
        u = rng.random(size) if u is None else u
        ps = np.array([p for p, _ in spec.quantiles])
        qs = np.array([q for _, q in spec.quantiles])
        if spec.log_scale:
            return np.clip(np.exp(np.interp(u, ps, np.log(qs))), spec.lo, spec.hi)
        return np.clip(np.interp(u, ps, qs), spec.lo, spec.hi)
    if spec.censored:  # a median estimated from data: values beyond a bound sit at it
        z = rng.normal(0.0, 1.0, size) if u is None else ndtri(np.clip(u, 1e-16, 1 - 1e-16))
        if spec.log_std is None:
            return np.clip(spec.mean + spec.std * z, spec.lo, spec.hi)
        return np.clip(spec.mean * np.exp(spec.log_std * z), spec.lo, spec.hi)
    if spec.log_std is None:
        return truncated_normal(rng, spec.mean, spec.std, spec.lo, spec.hi, size, u=u)
    lo = np.log(spec.lo) if spec.lo > 0 else -np.inf
    hi = np.log(spec.hi) if np.isfinite(spec.hi) else np.inf
    return np.exp(truncated_normal(rng, float(np.log(spec.mean)), spec.log_std, lo, hi, size, u=u))


def value_quantiles(info: TypicalProperty, value: TypicalValue, levels: NDArray[np.float64]) -> NDArray[np.float64]:
    """The quantiles at ``levels`` of the distribution synthetic scenes draw ``value`` from: its draws at those
    uniforms (every draw here is the inverse distribution function of a uniform)."""
    return sample_value(np.random.default_rng(0), value_spec(info, value), len(levels), u=np.asarray(levels, float))


def copula_uniforms(rng: np.random.Generator, copula: Copula | None, size: int) -> dict[str, NDArray[np.float64]]:
    """Per property of a class's copula, ``size`` uniform draws that are correlated as the copula says (none
    without one)."""
    if copula is None:
        return {}
    z = rng.standard_normal((size, len(copula.properties))) @ copula.factor.T
    return {p: ndtr(z[:, i]) for i, p in enumerate(copula.properties)}


@dataclass(frozen=True)
class SampledRelations:
    """The relations sampled in step 3, as parallel arrays (node indices are global within the batch)."""

    scene: NDArray[np.int64]
    subject: NDArray[np.int64]
    target: NDArray[np.int64]
    kind: NDArray[np.str_]
    name: NDArray[np.str_]
    placed: NDArray[np.bool_]   # True where this relation decided the subject's position


class _Block:
    """The state of one block of scenes while it is being generated: per-slot arrays of shape (S, M, ...)."""

    def __init__(self, plan: GenerationPlan, n: int, rng: np.random.Generator) -> None:
        self.plan, self.n, self.rng = plan, n, rng
        m = len(plan.slot_class)
        self.present = np.zeros((n, m), bool)
        self.centroid = np.zeros((n, m, 3))
        self.extents = np.zeros((n, m, 3))
        self.axes = np.zeros((n, m, 3, 3))
        self.z0 = np.full((n, m), np.nan)
        self.border = np.full((n, m), np.nan)
        self.measured = {name: np.full((n, m), np.nan) for name, _ in plan.measured}
        self.occupied = np.full((n, m, 4), np.nan)  # outer offset used beside each slot: left, right, behind, front

    # ------------------------------------------------------------- step 1: inclusion
    def include(self) -> None:
        plan, rng = self.plan, self.rng
        first = {}
        for s, (c, k) in enumerate(zip(plan.slot_class, plan.slot_instance)):
            if k == 0:
                first[c] = s
                self.present[:, s] = rng.random(self.n) < plan.occurrence[c]
            else:
                self.present[:, s] = self.present[:, first[c]] & (rng.random(self.n) < plan.repetition[c])

    # ------------------------------------------------------------- step 2: characterisation
    def characterise(self) -> None:
        plan, rng, n = self.plan, self.rng, self.n
        for s, c in enumerate(plan.slot_class):
            spec = plan.values[c]
            joint = copula_uniforms(rng, plan.copulas[c], n) if plan.copulas else {}

            def draw(prop: str, default: float) -> NDArray[np.float64]:
                v = spec.get(prop)
                return np.full(n, default) if v is None else sample_value(rng, v, n, u=joint.get(prop))

            yaw = rng.uniform(0.0, 2 * np.pi, n)
            shape = plan.shape[c]
            if shape == "lwh":
                a, b = draw("hasLength", 0.1), draw("hasWidth", 0.1)
                ext = np.stack([np.maximum(a, b), np.minimum(a, b), draw("hasHeight", 0.1)], axis=1)
                self.axes[:, s] = rotation_z(yaw)
                self.extents[:, s] = np.maximum(ext, _MIN_EXTENT)
            else:
                area = draw("hasArea" if shape == "patch" else "hasBiggestArea", 0.1)
                elong = np.maximum(draw("hasElongation", 1.0), 1.0)
                e1, e2 = np.sqrt(area * elong), np.sqrt(area / elong)
                # the thickness is at most just under the width, so that the sampled face stays the biggest one and
                # the orientation drawn for it is the one measured (a tie would let the measurement pick another face)
                e3 = np.zeros(n) if shape == "patch" else np.clip(draw("hasSize", 0.01) / np.maximum(area, 1e-9), _MIN_EXTENT,
                                                                   np.maximum(e2 * _THINNER, _MIN_EXTENT))
                self.extents[:, s] = np.stack([np.maximum(e1, _MIN_EXTENT), np.maximum(e2, _MIN_EXTENT), e3], axis=1)
                self.axes[:, s] = tilted_frames(yaw, draw("hasOrientation", 0.0))
            if "hasCentroidHeight" in spec:
                self.z0[:, s] = draw("hasCentroidHeight", 0.0)
            if "hasDistanceFromSupportBorder" in spec:
                self.border[:, s] = draw("hasDistanceFromSupportBorder", 0.0)
            for name, prop in plan.measured:
                if prop in spec:
                    self.measured[name][:, s] = draw(prop, np.nan)

    # ------------------------------------------------------------- the support surface
    def support(self) -> Supports:
        plan, rng, n = self.plan, self.rng, self.n
        if plan.support is None:
            self.table = None
            return Supports.none(n)
        spec = plan.support

        def draw(prop: str, default: float) -> NDArray[np.float64]:
            v = spec.get(prop)
            return np.full(n, default) if v is None else sample_value(rng, v, n)

        a, b = draw("hasLength", 1.0), draw("hasWidth", 1.0)
        length, width = np.maximum(np.maximum(a, b), 0.2), np.maximum(np.minimum(a, b), 0.2)
        height = draw("hasCentroidHeight", 0.75)
        yaw = rng.uniform(0.0, 2 * np.pi, n)
        self.table = (length, width, height, yaw)
        centre = np.stack([np.zeros(n), np.zeros(n), height], axis=1)
        return Supports(centre, rectangle_polygon(np.zeros((n, 2)), length, width, yaw))

    # ------------------------------------------------------------- geometry helpers
    def prims(self, idx: NDArray[np.intp], slot: NDArray[np.intp] | int) -> Primitives:
        slot = np.broadcast_to(slot, idx.shape)
        ext = self.extents[idx, slot]
        is_patch = ext[:, 2] == 0
        return Primitives(self.centroid[idx, slot], self.axes[idx, slot], ext, is_patch, np.full(len(idx), np.nan))

    def half_height(self, idx: NDArray[np.intp], s: int) -> NDArray[np.float64]:
        return radius_along(self.prims(idx, s), _UP)

    def rest_z(self, idx: NDArray[np.intp], s: int) -> NDArray[np.float64]:
        """Height of an object standing on the support, or on the floor when there is none."""
        base = self.table[2][idx] if self.table is not None else 0.0
        return base + self.half_height(idx, s)

    def own_z(self, idx: NDArray[np.intp], s: int) -> NDArray[np.float64]:
        """The sampled centroid height where the class has one (never sinking below the floor), else resting on the
        support or the floor."""
        z = self.z0[idx, s]
        return np.where(np.isfinite(z), np.maximum(z, self.half_height(idx, s)), self.rest_z(idx, s))

    def table_frame(self, xy: NDArray[np.float64], idx: NDArray[np.intp]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(forward, left) of a person at the nearest table border facing the centre; the room centre without a table."""
        if self.table is not None:
            length, width, _, yaw = (t[idx] for t in self.table)
            c, s = np.cos(yaw), np.sin(yaw)
            local = np.stack([c * xy[:, 0] + s * xy[:, 1], -s * xy[:, 0] + c * xy[:, 1]], axis=1)
            gaps = np.stack([length / 2 - local[:, 0], length / 2 + local[:, 0], width / 2 - local[:, 1], width / 2 + local[:, 1]], axis=1)
            inward = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])[np.argmin(gaps, axis=1)]
            forward = np.stack([c * inward[:, 0] - s * inward[:, 1], s * inward[:, 0] + c * inward[:, 1]], axis=1)
        else:
            norm = np.linalg.norm(xy, axis=1, keepdims=True)
            forward = np.where(norm > 1e-6, -xy / np.where(norm > 1e-6, norm, 1.0), np.array([[1.0, 0.0]]))
        left = np.stack([-forward[:, 1], forward[:, 0]], axis=1)
        return forward, left

    def clamp_to_table(self, idx: NDArray[np.intp], s: int) -> None:
        if self.table is None or len(idx) == 0:
            return
        length, width, _, yaw = (t[idx] for t in self.table)
        xy = self.centroid[idx, s, :2]
        c, sn = np.cos(yaw), np.sin(yaw)
        lx, ly = c * xy[:, 0] + sn * xy[:, 1], -sn * xy[:, 0] + c * xy[:, 1]
        p = self.prims(idx, s)
        ux = np.stack([c, sn, np.zeros_like(c)], axis=1)
        uy = np.stack([-sn, c, np.zeros_like(c)], axis=1)
        mx = np.maximum(length / 2 - radius_along(p, ux), 0.0)
        my = np.maximum(width / 2 - radius_along(p, uy), 0.0)
        lx, ly = np.clip(lx, -mx, mx), np.clip(ly, -my, my)
        self.centroid[idx, s, 0] = c * lx - sn * ly
        self.centroid[idx, s, 1] = sn * lx + c * ly

    # ------------------------------------------------------------- placement
    def place_free(self, idx: NDArray[np.intp], s: int, u0: NDArray[np.float64]) -> None:
        plan, rng = self.plan, self.rng
        if len(idx) == 0:
            return
        c, k = plan.slot_class[s], plan.slot_instance[s]
        if self.table is not None:
            length, width, _, yaw = (t[idx] for t in self.table)
            border = self.border[idx, s]
            has_border = np.isfinite(border)
            # Instances of a class spread evenly along the border (place settings), at their sampled border distance.
            u = (u0[idx] + k / plan.max_instances[c] + rng.normal(0.0, 0.02, len(idx))) % 1.0
            t = u * 2 * (length + width)
            x = np.select([t < length, t < length + width, t < 2 * length + width],
                          [t - length / 2, np.full_like(t, length / 2), length / 2 - (t - length - width)],
                          -length / 2 * np.ones_like(t))
            y = np.select([t < length, t < length + width, t < 2 * length + width],
                          [-width / 2 * np.ones_like(t), -width / 2 + (t - length), np.full_like(t, width / 2)],
                          width / 2 - (t - 2 * length - width))
            nx = np.select([t < length, t < length + width, t < 2 * length + width], [0.0, -1.0, 0.0], 1.0)
            ny = np.select([t < length, t < length + width, t < 2 * length + width], [1.0, 0.0, -1.0], 0.0)
            depth = np.minimum(np.where(has_border, border, 0.0), np.minimum(length, width) / 2)
            lx, ly = x + nx * depth, y + ny * depth
            anywhere = ~has_border
            lx[anywhere] = rng.uniform(-0.5, 0.5, anywhere.sum()) * length[anywhere]
            ly[anywhere] = rng.uniform(-0.5, 0.5, anywhere.sum()) * width[anywhere]
            cy, sy = np.cos(yaw), np.sin(yaw)
            self.centroid[idx, s, 0] = cy * lx - sy * ly
            self.centroid[idx, s, 1] = sy * lx + cy * ly
            self.centroid[idx, s, 2] = self.own_z(idx, s)
            self.clamp_to_table(idx, s)
        else:
            half = plan.scene_extent / 2
            self.centroid[idx, s, :2] = rng.uniform(-half, half, (len(idx), 2))
            self.centroid[idx, s, 2] = self.own_z(idx, s)

    def place_relative(self, idx: NDArray[np.intp], s: int, a: NDArray[np.intp], kind: str) -> None:
        """Place slot ``s`` of scenes ``idx`` relative to partner slots ``a`` so that ``kind`` holds."""
        rng, n = self.rng, len(idx)
        if n == 0:
            return
        pa = self.prims(idx, a)
        pb = self.prims(idx, s)
        tol = self.plan.contact_tolerance
        if kind in ("on", "under"):
            # A random point of the partner's horizontal footprint, keeping the subject's centre over it.
            order = np.argsort(np.abs(pa.axes[:, 2, :]), axis=1)[:, :2]
            offset = np.zeros((n, 3))
            for col in range(2):
                axis = pa.axes[np.arange(n), :, order[:, col]]
                half = 0.5 * pa.extents[np.arange(n), order[:, col]]
                room = np.maximum(half - radius_along(pb, axis), 0.0)
                offset += (rng.uniform(-1.0, 1.0, n) * room)[:, None] * axis
            xy = pa.centroid[:, :2] + offset[:, :2]
            hb = radius_along(pb, _UP)
            ha = radius_along(pa, _UP)
            z0 = self.z0[idx, s]
            if kind == "on":
                base = pa.centroid[:, 2] + ha + hb
                z = np.where(np.isfinite(z0), np.clip(z0, base, base + tol), base)
            else:
                base = pa.centroid[:, 2] - ha - hb
                z = np.where(np.isfinite(z0), np.clip(z0, base - tol, base), base)
            self.centroid[idx, s, :2] = xy
            self.centroid[idx, s, 2] = z
        elif kind == "near":
            # Along a random horizontal direction, the distance at which the box gap equals a target gap drawn from
            # [0, 0.8 x context range]: found by bisection, since the gap is a convex function of that distance.
            angle = rng.uniform(0.0, 2 * np.pi, n)
            d = np.stack([np.cos(angle), np.sin(angle), np.zeros(n)], axis=1)
            target = rng.uniform(0.0, 0.8, n) * self.plan.context_range
            z = self.own_z(idx, s)
            lo = np.zeros(n)
            hi = radius_along(pa, d) + radius_along(pb, d) + target + 1e-3
            pair = np.arange(n)
            axes, radii = gap_axes(Primitives.concatenate([pa, pb]), pair, pair + n)
            delta = np.zeros((n, 3))
            delta[:, 2] = z - pa.centroid[:, 2]
            # Sampled heights may already separate the two more than the target: then aim just past that gap, so
            # that the subject stands beside its partner rather than straight above or below it.
            target = np.maximum(target, gap_from_axes(axes, radii, delta) + 0.01 * self.plan.context_range)
            for _ in range(16):
                mid = 0.5 * (lo + hi)
                delta[:, :2] = mid[:, None] * d[:, :2]
                small = gap_from_axes(axes, radii, delta) <= target
                lo, hi = np.where(small, mid, lo), np.where(small, hi, mid)
            self.centroid[idx, s, :2] = pa.centroid[:, :2] + lo[:, None] * d[:, :2]
            self.centroid[idx, s, 2] = z
        else:
            forward, left = self.table_frame(pa.centroid[:, :2], idx)
            side = {"left": (left, 0), "right": (-left, 1), "behind": (forward, 2), "front": (-forward, 3)}[kind]
            direction, slot_side = side
            d3 = np.concatenate([direction, np.zeros((n, 1))], axis=1)
            used = self.occupied[idx, a, slot_side]
            used = np.where(np.isfinite(used), used, radius_along(pa, d3))
            rb = radius_along(pb, d3)
            offset = used + rng.uniform(0.5, 3.0, n) * tol + rb
            self.occupied[idx, a, slot_side] = offset + rb
            across = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
            xy = pa.centroid[:, :2] + offset[:, None] * direction + rng.normal(0.0, tol, n)[:, None] * across
            self.centroid[idx, s, :2] = xy
            self.centroid[idx, s, 2] = self.own_z(idx, s)
        self.clamp_to_table(idx, s)

    def place(self) -> list[tuple[NDArray[np.intp], int, int, str, str, NDArray[np.bool_]]]:
        """Steps 3 and 4 of placement: sample relations, then place slot after slot. Returns the sampled relations
        as (scene indices, subject slot, target slot, kind, name, decided-placement flags)."""
        plan, rng, n = self.plan, self.rng, self.n
        m = len(plan.slot_class)
        position = np.arange(m)  # slots are already in placement order
        slots_of = {c: np.flatnonzero(plan.slot_class == c) for c in range(len(plan.class_names))}
        sampled = []  # (subject slot, target slot per scene (-1 none), relation)
        for r in plan.relations:
            targets = slots_of[r.target]
            for s in slots_of[r.subject]:
                # the partner: the target instance with the same number when present, else a random present one
                k = plan.slot_instance[s]
                pref = targets[k % len(targets)]
                noise = rng.random((n, len(targets))) * self.present[:, targets]
                fallback = targets[np.argmax(noise, axis=1)]
                partner = np.where(self.present[:, pref], pref, fallback)
                holds = self.present[:, s] & self.present[np.arange(n), partner] & (rng.random(n) < r.probability)
                sampled.append((s, np.where(holds, partner, -1), r))
        u0 = rng.random(n)
        u0_class = {c: (u0 + rng.random(n)) % 1.0 for c in slots_of}
        decided: dict[int, NDArray[np.int64]] = {}
        for s in range(m):
            # candidates: relations joining s to an already placed slot, seen from s (inverse when s is the target)
            cands = []
            for i, (subj, partner, r) in enumerate(sampled):
                if subj == s:
                    ok = (partner >= 0) & (position[np.maximum(partner, 0)] < position[s])
                    cands.append((PRIORITY[r.kind], r.kind, partner, ok, i))
                else:
                    ok = (partner == s) & (position[subj] < position[s])
                    if np.any(ok):
                        cands.append((PRIORITY[INVERSE[r.kind]], INVERSE[r.kind], np.full(n, subj), ok, i))
            cands.sort(key=lambda c: c[0])
            todo = self.present[:, s].copy()
            choice = np.full(n, -1, dtype=np.int64)
            for _, kind, partner, ok, i in cands:
                pick = todo & ok
                if np.any(pick):
                    idx = np.flatnonzero(pick)
                    self.place_relative(idx, s, partner[idx], kind)
                    choice[idx] = i
                    todo &= ~pick
            self.place_free(np.flatnonzero(todo), s, u0_class[plan.slot_class[s]])
            decided[s] = choice
        out = []
        for i, (subj, partner, r) in enumerate(sampled):
            scenes = np.flatnonzero(partner >= 0)
            if len(scenes) == 0:
                continue
            flags = (decided[subj][scenes] == i) | _decided_by_target(decided, partner, scenes, i)
            out.append((scenes, subj, partner[scenes], r.kind, r.name, flags))
        return out


def _decided_by_target(decided: dict[int, NDArray[np.int64]], partner: NDArray[np.int64], scenes: NDArray[np.intp], i: int) -> NDArray[np.bool_]:
    flags = np.zeros(len(scenes), bool)
    targets = partner[scenes]
    for t in np.unique(targets):
        sel = targets == t
        flags[sel] = decided[int(t)][scenes[sel]] == i
    return flags


class SceneGenerator:
    """Samples synthetic scenes from a domain model.

    Parameters
    ----------
    domain : DomainModel
    random_state : int, Generator or None, default=None
        Seed; the same seed, number of scenes and ``block_size`` give the same scenes.
    block_size : int, default=10000
        Scenes generated together (vectorised); bounds memory for large runs.

    Examples
    --------
    >>> from kbrec import load_domain
    >>> from kbrec.synth import SceneGenerator
    >>> batch = SceneGenerator(load_domain("office"), random_state=0).sample(100)
    >>> batch.n_scenes
    100
    """

    def __init__(self, domain: DomainModel, *, random_state: RandomState = None, block_size: int = 10_000) -> None:
        self.domain = domain
        self.random_state = random_state
        self.block_size = block_size

    def _plan(self) -> GenerationPlan:
        if getattr(self, "plan_", None) is None:
            self.plan_ = compile_plan(self.domain)
        return self.plan_

    def iter_blocks(self, n_scenes: int, *, with_relations: bool = False) -> Iterator[SceneBatch | tuple[SceneBatch, SampledRelations]]:
        """Generate ``n_scenes`` scenes block by block (each a SceneBatch with its context edges)."""
        if not isinstance(n_scenes, (int, np.integer)) or n_scenes < 0:
            raise ValueError(f"n_scenes must be a non-negative integer, got {n_scenes!r}")
        if self.block_size < 1:
            raise ValueError(f"block_size must be >= 1, got {self.block_size}")
        plan = self._plan()
        seed = check_random_state(self.random_state).integers(2**63)
        for b, start in enumerate(range(0, n_scenes, self.block_size)):
            rng = np.random.default_rng([int(seed), b])
            size = min(self.block_size, n_scenes - start)
            batch, relations = _generate_block(plan, size, start, rng)
            yield (batch, relations) if with_relations else batch

    def sample(self, n_scenes: int) -> SceneBatch:
        """All ``n_scenes`` scenes in one SceneBatch."""
        blocks = list(self.iter_blocks(n_scenes))
        if not blocks:
            return _empty(self._plan())
        return blocks[0] if len(blocks) == 1 else SceneBatch.concatenate(blocks)  # type: ignore[arg-type]

    def sample_with_relations(self, n_scenes: int) -> tuple[SceneBatch, SampledRelations]:
        """Scenes plus the relations sampled in the context-creation step (for inspection and tests)."""
        parts = list(self.iter_blocks(n_scenes, with_relations=True))
        if not parts:
            return _empty(self._plan()), SampledRelations(*(np.zeros(0, dtype=t) for t in (np.int64, np.int64, np.int64, str, str, bool)))
        batches = [p[0] for p in parts]  # type: ignore[index]
        rels = [p[1] for p in parts]  # type: ignore[index]
        node_offsets = np.cumsum([0] + [b.n_nodes for b in batches])[:-1]
        scene_offsets = np.cumsum([0] + [b.n_scenes for b in batches])[:-1]
        joined = SampledRelations(
            scene=np.concatenate([r.scene + o for r, o in zip(rels, scene_offsets)]),
            subject=np.concatenate([r.subject + o for r, o in zip(rels, node_offsets)]),
            target=np.concatenate([r.target + o for r, o in zip(rels, node_offsets)]),
            kind=np.concatenate([r.kind for r in rels]),
            name=np.concatenate([r.name for r in rels]),
            placed=np.concatenate([r.placed for r in rels]),
        )
        return (SceneBatch.concatenate(batches) if len(batches) > 1 else batches[0]), joined


def _empty(plan: GenerationPlan) -> SceneBatch:
    return SceneBatch(scene_ids=np.zeros(0, dtype=str), node_ptr=np.zeros(1, dtype=np.int64), object_ids=np.zeros(0, dtype=str),
                      labels=np.zeros(0, dtype=np.int64), primitives=Primitives.boxes(np.zeros((0, 3)), np.zeros((0, 3))),
                      measured={}, confidence=None, track_ids=np.zeros(0, dtype=str), supports=Supports.none(0),
                      edges=np.zeros((0, 2), dtype=np.int64), class_names=plan.class_names)


def _generate_block(plan: GenerationPlan, n: int, start: int, rng: np.random.Generator) -> tuple[SceneBatch, SampledRelations]:
    block = _Block(plan, n, rng)
    block.include()
    block.characterise()
    supports = block.support()
    relations = block.place()

    # Flatten present slots into nodes, in a random order within each scene (so no class always comes first).
    m = len(plan.slot_class)
    keys = np.where(block.present, rng.random((n, m)), np.inf)
    order = np.argsort(keys, axis=1)
    counts = block.present.sum(axis=1)
    rows = np.repeat(np.arange(n), counts)
    cols = order[np.arange(m)[None, :] < counts[:, None]]
    node_of = np.full((n, m), -1, dtype=np.int64)
    node_of[rows, cols] = np.arange(len(rows))
    ext = block.extents[rows, cols]
    prims = Primitives(block.centroid[rows, cols], block.axes[rows, cols], ext, ext[:, 2] == 0, np.full(len(rows), np.nan))
    node_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    within = np.arange(len(rows)) - node_ptr[rows]
    object_ids = np.char.add("o", within.astype(str))
    scene_ids = np.char.add("synthetic-", (start + np.arange(n)).astype(str))
    measured = {name: values[rows, cols] for name, values in block.measured.items()}
    batch = SceneBatch(scene_ids=scene_ids, node_ptr=node_ptr, object_ids=object_ids,
                       labels=plan.slot_class[cols].astype(np.int64), primitives=prims, measured=measured, confidence=None,
                       track_ids=np.full(len(rows), "", dtype=str), supports=supports, edges=None,
                       class_names=plan.class_names)
    batch = batch.with_edges(context_edges(node_ptr, prims, plan.context_range, max_neighbours=plan.context_neighbours))
    rel_scene, rel_subject, rel_target, rel_kind, rel_name, rel_placed = [], [], [], [], [], []
    for scenes, subj, partner, kind, name, flags in relations:
        rel_scene.append(scenes)
        rel_subject.append(node_of[scenes, subj])
        rel_target.append(node_of[scenes, partner])
        rel_kind.append(np.full(len(scenes), kind))
        rel_name.append(np.full(len(scenes), name))
        rel_placed.append(flags)

    def cat(parts: list[np.ndarray], dtype: type) -> np.ndarray:
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype=dtype)

    sampled = SampledRelations(cat(rel_scene, np.int64), cat(rel_subject, np.int64), cat(rel_target, np.int64),
                               cat(rel_kind, str), cat(rel_name, str), cat(rel_placed, bool))
    return batch, sampled


def generate_scenes(domain: DomainModel, n_scenes: int = 100, *, random_state: RandomState = 0) -> SceneBatch:
    """``n_scenes`` synthetic scenes of a domain (a shortcut for ``SceneGenerator(...).sample``)."""
    return SceneGenerator(domain, random_state=random_state).sample(n_scenes)
