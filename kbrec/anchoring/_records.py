"""What the world model hands out: its parameters, anchor snapshots, and what one frame did."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["WorldParams", "Anchor", "RecognisedObject", "FrameResult"]


@dataclass(frozen=True)
class WorldParams:
    """Anchoring thresholds (documented defaults; see the README's anchoring section).

    Parameters
    ----------
    gate : float, default=0.25
        Metres: a detection is compared only with anchors whose centroid is this close.
    min_similarity : float, default=0.5
        A detection assigned to an anchor with a lower matcher probability starts a new anchor instead.
    fusion_window : int, default=10
        Geometry and local confidences are running means over about this many observations (older ones fade).
    miss_limit : int, default=5
        Frames in a row an anchor may be in view (centroid inside the image, within range) without a matching
        detection before it is retired; each miss halves its ``existence``.
    max_unseen : float, default=600.0
        Seconds since an anchor was last seen after which it is retired.
    view_margin : float, default=25.0
        Pixels: an anchor this close to the image border is not expected to be seen (it may be cut off).
    use_context : bool, default=True
        Put out-of-view anchors within the context range into the scene graph (the published "A").
    use_confidence : bool, default=True
        Give the CRF the anchors' local confidences (the published "Loc").
    merge_overlap : float, default=0.6
        An anchor whose box lies this much (share of its volume) inside a just-observed anchor's box, or the other
        way round, is the same object seen twice: the two are folded into the older one.
    min_context_observations : int, default=2
        Out-of-view anchors join the scene graph only once seen this often (a one-off detection may be a fragment
        or noise).
    change_log : int, default=10000
        How many changes ``changed_since`` can look back over (each holds an anchor snapshot, about 3 KB; a
        robot seeing 15 objects per frame logs 15 changes per frame).
    reject : bool, default=True
        An anchor whose fused features fit no class (the CRF's ``class_atypicality`` above 1 for every class) is
        ``unknown``: ``Anchor.unknown``, with its per-class ``atypicality``; the store types it
        ``kbrec:UnknownObject``. Its distribution and ``class_name`` stay the CRF's.
    """

    gate: float = 0.25
    min_similarity: float = 0.5
    fusion_window: int = 10
    miss_limit: int = 5
    max_unseen: float = 600.0
    view_margin: float = 25.0
    use_context: bool = True
    use_confidence: bool = True
    merge_overlap: float = 0.6
    min_context_observations: int = 2
    change_log: int = 10_000
    reject: bool = True

    def __post_init__(self) -> None:
        for name in ("gate", "max_unseen"):
            if not getattr(self, name) > 0:
                raise ValueError(f"The {name!r} world parameter must be > 0. Got {getattr(self, name)!r}.")
        if not 0.0 <= self.min_similarity <= 1.0:
            raise ValueError(f"The 'min_similarity' world parameter must be in [0, 1]. Got {self.min_similarity!r}.")
        if self.fusion_window < 1 or self.miss_limit < 1:
            raise ValueError("The 'fusion_window' and 'miss_limit' world parameters must be >= 1.")


_UPRIGHT = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True, kw_only=True)
class Anchor:
    """A persistent object of the world model (a snapshot; the world keeps updating its own copy).

    ``class_name`` and ``probability`` are the most probable class of ``distribution`` (class -> probability) and
    its probability; the box is ``centroid``, ``extents`` along the columns of ``axes`` (upright by default);
    ``first_seen`` / ``last_seen`` are seconds, ``observations`` how often it was seen, ``misses`` how many frames
    in a row it should have been and was not. :meth:`from_distribution` fills the class from the distribution.
    """

    id: str
    class_name: str
    probability: float
    distribution: dict[str, float]
    centroid: tuple[float, float, float]
    extents: tuple[float, float, float]
    axes: tuple[tuple[float, float, float], ...] = _UPRIGHT
    confidence: dict[str, float] | None = None
    track: str = ""
    first_seen: float = 0.0
    last_seen: float = 0.0
    observations: int = 1
    misses: int = 0
    features: dict[str, float] = field(default_factory=dict)
    class_iri: str = ""
    unknown: bool = False  # fits no class: ``class_name`` is then only the most probable of them
    atypicality: dict[str, float] | None = None  # class -> how far the object is from it, in the class's own scale

    def __post_init__(self) -> None:
        if len(self.centroid) != 3 or len(self.extents) != 3 or np.shape(self.axes) != (3, 3):
            raise ValueError(f"anchor {self.id}: centroid and extents need 3 numbers and axes 3 rows of 3; got "
                             f"{len(self.centroid)}, {len(self.extents)} and shape {np.shape(self.axes)}")
        if self.class_name not in self.distribution:
            raise ValueError(f"anchor {self.id}: its class {self.class_name!r} is not in its distribution")

    @classmethod
    def from_distribution(cls, *, id: str, distribution: dict[str, float], centroid: tuple[float, float, float],
                          extents: tuple[float, float, float], **rest: Any) -> Anchor:
        """An anchor whose class and probability are its distribution's most probable class (``rest``: the other
        fields by name)."""
        name = max(distribution, key=distribution.__getitem__)
        return cls(id=id, class_name=name, probability=float(distribution[name]), distribution=dict(distribution),
                   centroid=centroid, extents=extents, **rest)

    @property
    def existence(self) -> float:
        """Belief that the object is still there: halves with every frame it should have been seen and was not."""
        return 0.5 ** self.misses


@dataclass(frozen=True)
class RecognisedObject:
    """One detection of a frame, anchored and recognised."""

    detection: int
    anchor_id: str
    class_name: str
    probability: float
    distribution: tuple[float, ...]
    new: bool


@dataclass(frozen=True)
class FrameResult:
    """What one call of :meth:`World.observe` did.

    ``objects`` are the frame's detections in input order (after dropping unusable ones, see ``kept``);
    ``context`` the ids of anchors out of view that the scene graph used; ``edges`` its edges as anchor-id pairs.
    """

    timestamp: float
    objects: tuple[RecognisedObject, ...]
    context: tuple[str, ...]
    edges: tuple[tuple[str, str], ...]
    created: tuple[str, ...]
    retired: tuple[str, ...]
    kept: NDArray[np.intp]
    notes: tuple[str, ...]
    seconds: float
    class_names: tuple[str, ...] = field(repr=False, default=())

    @property
    def graph(self) -> Any:
        """The frame's scene graph as a networkx Graph (nodes are anchor ids, attribute ``in_view``)."""
        import networkx as nx

        g = nx.Graph()
        g.add_nodes_from((o.anchor_id for o in self.objects), in_view=True)
        g.add_nodes_from(self.context, in_view=False)
        g.add_edges_from(self.edges)
        return g
