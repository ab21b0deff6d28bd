"""Keep-out zones as an environment sees them: which the UAV is inside, and the entries and exits of each move."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import shapely

from mission.schema import KOZ

from .environment import KOZEvent


class KOZWatch:
    """The mission's KOZs and the set the UAV is inside; `move` gives the events of one straight sub-step."""

    def __init__(self, kozs: Iterable[KOZ], x: float, y: float) -> None:
        self._polygons = [(k.id, shapely.Polygon(k.polygon)) for k in kozs]
        for _, poly in self._polygons:
            shapely.prepare(poly)
        self.inside: set[str] = self.at(x, y)

    def at(self, x: float, y: float) -> set[str]:
        """The KOZs that contain (or touch) the point."""
        return {kid for kid, poly in self._polygons if shapely.intersects_xy(poly, x, y)}

    def crossed(self, a: np.ndarray, b: np.ndarray) -> set[str]:
        """KOZs that the straight sub-step from a to b touches (even where both ends are outside)."""
        if not self._polygons or float(np.hypot(*(b[:2] - a[:2]))) < 1e-9:
            return set()
        seg = shapely.LineString([(float(a[0]), float(a[1])), (float(b[0]), float(b[1]))])
        return {kid for kid, poly in self._polygons if poly.intersects(seg)}

    def move(self, a: np.ndarray, b: np.ndarray, t: float) -> list[KOZEvent]:
        """Entries, then exits, of the sub-step from a to b ending at time t; a corner clipped in between is both."""
        now = self.at(float(b[0]), float(b[1]))
        crossed = self.crossed(a, b) - now - self.inside
        x, y = float(b[0]), float(b[1])
        events = [KOZEvent(kid, t, x, y, entered=True) for kid in sorted((now - self.inside) | crossed)]
        events += [KOZEvent(kid, t, x, y, entered=False) for kid in sorted((self.inside - now) | crossed)]
        self.inside = now
        return events
