"""Building a world's drivable road graph edge by edge."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .types import RoadGraph

__all__ = ["RoadGraphBuilder"]


@dataclass
class RoadGraphBuilder:
    """Accumulates nodes and edges; ``build`` drops nodes left without edges."""

    nodes: list[np.ndarray] = field(default_factory=list)
    edges: list[tuple[int, int]] = field(default_factory=list)
    polylines: list[np.ndarray] = field(default_factory=list)
    widths: list[float] = field(default_factory=list)
    speeds: list[float] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    lane_offsets: list[float] = field(default_factory=list)
    one_way: list[bool] = field(default_factory=list)

    def add_node(self, xy: np.ndarray) -> int:
        self.nodes.append(np.asarray(xy, dtype=np.float64).copy())
        return len(self.nodes) - 1

    def add_edge(
        self,
        a: int,
        b: int,
        polyline: np.ndarray,
        width: float,
        speed: float,
        kind: str,
        lane_offset: float,
        one_way: bool = False,
    ) -> int:
        """Edge a -> b; the polyline's ends are snapped onto the two nodes."""
        p = np.array(polyline, dtype=np.float64)
        p[0], p[-1] = self.nodes[a], self.nodes[b]
        self.edges.append((a, b))
        self.polylines.append(p)
        self.widths.append(float(width))
        self.speeds.append(float(speed))
        self.kinds.append(kind)
        self.lane_offsets.append(float(lane_offset))
        self.one_way.append(bool(one_way))
        return len(self.edges) - 1

    def build(self) -> tuple[RoadGraph, np.ndarray, dict]:
        """(graph, old->new node index map (-1 for dropped), per-edge meta)."""
        used = np.zeros(len(self.nodes), dtype=bool)
        for a, b in self.edges:
            used[a] = used[b] = True
        remap = np.full(len(self.nodes), -1, dtype=np.int64)
        remap[used] = np.arange(int(used.sum()))
        nodes = np.array([n for n, u in zip(self.nodes, used, strict=True) if u]).reshape(-1, 2)
        edges = remap[np.array(self.edges, dtype=np.int64).reshape(-1, 2)]
        graph = RoadGraph(
            nodes=nodes,
            edges=edges,
            polylines=tuple(self.polylines),
            widths=np.array(self.widths),
            speed_limits=np.array(self.speeds),
        )
        meta = {
            "edge_kind": list(self.kinds),
            "lane_offset_m": [round(v, 3) for v in self.lane_offsets],
            "one_way": list(self.one_way),
        }
        return graph, remap, meta
