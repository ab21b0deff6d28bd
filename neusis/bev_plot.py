"""Bird's-eye-view plot of a scenario: the neighbourhood, every car, the AOIs, KOZs and start, as a PNG.

Drawn with matplotlib's object API (`Figure` + `FigureCanvasAgg`), never pyplot's global state, so it is
safe in threads and headless processes. Every layer is one collection, so a full 500 m world (hundreds of
houses, trees and cars) draws and saves in about half a second.

Coordinates are ENU metres with the origin at the centre of the world: x east, y north.
Without `show_truth` nothing in the image depends on `scenario.truth`.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import shapely
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.legend_handler import HandlerTuple
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, Patch as LegendPatch, Rectangle
from matplotlib.text import Text
from matplotlib.transforms import Bbox

import mission
from mission.geometry import OrientedBox
from mission.io import atomic_write
from mission.layout import CarSpec
from mission.vocabulary import PAINT_RGB, named_attributes

__all__ = ["draw_scenario"]

GRASS = "#8fae6a"
#: Ground patch colours, in drawing order (the simulator's: sidewalks lie above roads).
PATCH_COLORS: dict[str, str] = {"road": "#5d5f62", "sidewalk": "#c4c4c0", "driveway": "#a3a29d", "marking": "#f2f2ea"}
HOUSE_EDGE = "#2b2b2b"
AOI_COLOR = "#1f4fd1"
KOZ_COLOR = "#d62020"
START_COLOR = "#ff00c8"
SEDAN_LW = 0.3
SUV_LW = 0.85
#: Ring colours of the EOIs (by index in the mission, not by truth); none is the start's magenta.
EOI_RING_COLORS = ("#00e5ff", "#ffd400", "#ff7a00", "#7cff00", "#b266ff", "#ffffff")
FIGSIZE_IN = (11.4, 9.2)
TRUTH_RING_M = 13.0  # ring diameter: a 4.9 m car sits wholly inside it

_Z = {"ground": 1, "marking": 2, "barrier": 3, "house": 4, "car": 5, "tree": 6, "aoi": 7, "koz": 8,
      "start": 9, "truth": 10, "label": 20}


def _rgb(c: Sequence[int]) -> tuple[float, float, float]:
    return (c[0] / 255.0, c[1] / 255.0, c[2] / 255.0)


def _boxes(boxes: Iterable[OrientedBox]) -> list[np.ndarray]:
    return [b.corners() for b in boxes]


def _car_corners(car: CarSpec) -> np.ndarray:
    length, width, _ = car.dimensions
    return OrientedBox(car.x, car.y, car.yaw, length, width).corners()


def _eoi_swatch(description: str) -> tuple[tuple[float, float, float], float] | None:
    """Fill colour and outline width of a car matching an EOI description, if it names one colour."""
    named = named_attributes(description)
    if len(named.colors) != 1:
        return None
    color = _rgb(PAINT_RGB[next(iter(named.colors))])
    return color, (SUV_LW if named.types == frozenset({"suv"}) else SEDAN_LW)


def _legend_text(text: str, width: int = 30, max_lines: int = 3) -> str:
    """Wrap a legend entry to the legend column, eliding what does not fit in `max_lines`."""
    lines = textwrap.wrap(" ".join(text.split()), width, break_long_words=True) or [""]
    if len(lines) > max_lines:
        lines = lines[:max_lines]
        lines[-1] = lines[-1][: width - 1].rstrip() + "\u2026"
    return "\n".join(lines)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _aoi_label(aoi: mission.AOI, eoi_order: list[str]) -> str:
    items = sorted(aoi.priors.items(), key=lambda kv: (eoi_order.index(kv[0]) if kv[0] in eoi_order else 99, kv[0]))
    items = [(k, p) for k, p in items if p > 0]
    if not items:
        return f"{aoi.id}\n(no EOI prior)"
    parts = [f"{k} {p:.2f}" for k, p in items]
    lines = [", ".join(parts[i:i + 2]) for i in range(0, len(parts), 2)]
    return aoi.id + "\n" + "\n".join(lines)


#: A label position: (data point, ha, va, offset in points, where it must lie relative to its own polygon:
#: "out" = clear of it, "in" = inside it, None = anywhere).
Anchor = tuple[np.ndarray, str, str, tuple[float, float], str | None]


def _corner_candidates(poly: np.ndarray) -> list[Anchor]:
    """Label positions for an AOI, best first: hanging off one of its corners outside the AOI, the
    lower-left corner first (so the label hides nothing inside it), else inside a corner."""
    s, d = poly[:, 0] + poly[:, 1], poly[:, 0] - poly[:, 1]
    ll, ur = poly[int(np.argmin(s))], poly[int(np.argmax(s))]
    lr, ul = poly[int(np.argmax(d))], poly[int(np.argmin(d))]
    g, i = 4.0, 5.0
    # per corner, the quadrants the label may hang into, nearest the lower-left first
    quadrants = {"ll": (("left", "top"), ("right", "top"), ("right", "bottom")),
                 "lr": (("right", "top"), ("left", "top"), ("left", "bottom")),
                 "ul": (("right", "top"), ("right", "bottom"), ("left", "bottom")),
                 "ur": (("right", "bottom"), ("left", "bottom"), ("left", "top"))}
    out: list[Anchor] = []
    for name, v in (("ll", ll), ("lr", lr), ("ul", ul), ("ur", ur)):
        for ha, va in quadrants[name]:
            out.append((v, ha, va, (g / 2 if ha == "left" else -g / 2, -g if va == "top" else g), "out"))
    out += [(ll, "left", "bottom", (i, i), "in"), (lr, "right", "bottom", (-i, i), "in"),
            (ul, "left", "top", (i, -i), "in"), (ur, "right", "top", (-i, -i), "in"),
            (ll, "left", "bottom", (i, i), None)]
    return out


class _LabelPlacer:
    """Greedy label placement: each label takes its first candidate anchor that stays inside the axes and
    overlaps neither an earlier label nor any of its obstacles (else its first candidate)."""

    def __init__(self, ax, renderer) -> None:
        self.ax, self.renderer = ax, renderer
        self.taken: list[Bbox] = []
        self.frame = ax.get_window_extent(renderer)

    def _data_box(self, bb: Bbox) -> shapely.Polygon:
        (x0, y0), (x1, y1) = self.ax.transData.inverted().transform([(bb.x0, bb.y0), (bb.x1, bb.y1)])
        return shapely.box(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))

    def place(self, text: str, candidates: list[Anchor], own: shapely.Polygon | None = None,
              obstacles: Sequence[shapely.Polygon] = (), inside_obstacles: Sequence[shapely.Polygon] = (),
              **style: object) -> Text:
        """Place `text` at its first acceptable candidate. A candidate inside `own` must also keep clear
        of `inside_obstacles` (the cars in it), since a label there would hide them."""
        first: tuple[Text, Bbox] | None = None
        for xy, ha, va, off, where in candidates:
            t = self.ax.annotate(text, xy=(float(xy[0]), float(xy[1])), xytext=off, textcoords="offset points",
                                 ha=ha, va=va, multialignment="left", zorder=_Z["label"],
                                 annotation_clip=False, **style)
            bb = t.get_window_extent(self.renderer).padded(3.0)  # the padding covers the text's bbox patch
            if first is None:
                first = (t, bb)
            if self._ok(bb, own, where, list(obstacles) + (list(inside_obstacles) if where == "in" else [])):
                if first[0] is not t:
                    first[0].remove()
                self.taken.append(bb)
                return t
            if first[0] is not t:
                t.remove()
        assert first is not None
        self.taken.append(first[1])
        return first[0]

    def _ok(self, bb: Bbox, own: shapely.Polygon | None, where: str | None,
            obstacles: Sequence[shapely.Polygon]) -> bool:
        if not (bb.x0 >= self.frame.x0 and bb.x1 <= self.frame.x1 and bb.y0 >= self.frame.y0
                and bb.y1 <= self.frame.y1):
            return False
        if any(bb.overlaps(o) for o in self.taken):
            return False
        area = self._data_box(bb)
        if any(area.intersects(o) for o in obstacles):
            return False
        if own is not None and where == "out" and area.intersects(own):
            return False
        if own is not None and where == "in" and not own.contains(area):
            return False
        return True


def draw_scenario(scenario: mission.Scenario, out_path: str | Path, show_truth: bool = False,
                  dpi: int = 110, overlay: Callable[[Any, dict[str, Any]], None] | None = None,
                  title_extra: str = "", world: mission.ResolvedWorld | None = None) -> Path:
    """Draw the scenario's bird's-eye view to a PNG at `out_path` (written atomically) and return the path.

    With `show_truth`, each EOI's true car (``scenario.truth``) is ringed and labelled with the EOI id;
    without it the image reveals nothing about the truth. `overlay(ax, eoi_colors)` draws on top
    (a flight path, reports) before the figure is saved; `world` is the scenario's resolved world, when the
    caller has it already.
    """
    out = Path(out_path)
    world = world or mission.resolve_world(scenario)
    layout = world.layout
    half = scenario.world.size_m / 2
    eois = scenario.mission.eois
    eoi_ids = [e.id for e in eois]

    fig_w, fig_h = FIGSIZE_IN
    left, bottom, side = 0.75, 0.6, 7.75  # inches: a square map, legends to its right, title above
    fig = Figure(figsize=FIGSIZE_IN, dpi=dpi, facecolor="white")
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((left / fig_w, bottom / fig_h, side / fig_w, side / fig_h))
    ax.set_facecolor(GRASS)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.tick_params(labelsize=8)
    ax.set_axisbelow(False)

    # --- static layout -------------------------------------------------------------------------------
    for kind, color in PATCH_COLORS.items():
        polys = _boxes(p.box for p in layout.patches if p.kind == kind)
        if polys:
            ax.add_collection(PolyCollection(polys, facecolors=color, edgecolors="none",
                                             linewidths=0, zorder=_Z["marking" if kind == "marking" else "ground"],
                                             antialiased=True))
    if layout.barriers:
        ax.add_collection(PolyCollection(
            _boxes(b.box for b in layout.barriers),
            facecolors=[_rgb(b.color) for b in layout.barriers], edgecolors=[_rgb(b.color) for b in layout.barriers],
            linewidths=[0.5 if b.kind == "hedge" else 0.7 for b in layout.barriers], zorder=_Z["barrier"]))
    if layout.houses:
        ax.add_collection(PolyCollection(
            _boxes(h.box for h in layout.houses), facecolors=[_rgb(h.roof_color) for h in layout.houses],
            edgecolors=HOUSE_EDGE, linewidths=0.45, zorder=_Z["house"]))

    # --- cars: one collection, the same for generated, distractor and EOI cars --------------------------
    cars = sorted(world.cars, key=lambda c: (c.x, c.y, c.id))  # order independent of ids
    if cars:
        ax.add_collection(PolyCollection(
            [_car_corners(c) for c in cars], facecolors=[_rgb(PAINT_RGB[c.color]) for c in cars],
            edgecolors="black", linewidths=[SUV_LW if c.type == "suv" else SEDAN_LW for c in cars],
            zorder=_Z["car"]))

    if layout.trees:
        d = np.array([2.0 * t.canopy_radius for t in layout.trees])
        ax.add_collection(EllipseCollection(
            d, d, np.zeros_like(d), units="xy", offsets=np.array([(t.x, t.y) for t in layout.trees]),
            offset_transform=ax.transData, facecolors=[(*_rgb(t.color), 0.42) for t in layout.trees],
            edgecolors=(0.12, 0.30, 0.10, 0.55), linewidths=0.3, zorder=_Z["tree"]))

    # --- mission ----------------------------------------------------------------------------------------
    aoi_polys = [np.asarray(a.polygon, dtype=float) for a in scenario.mission.aois]
    ax.add_collection(PolyCollection(aoi_polys, closed=True, facecolors=(0.12, 0.31, 0.82, 0.07),
                                     edgecolors=AOI_COLOR, linewidths=2.4, zorder=_Z["aoi"]))
    koz_polys = [np.asarray(k.polygon, dtype=float) for k in scenario.mission.kozs]
    if koz_polys:
        ax.add_collection(PolyCollection(koz_polys, closed=True, facecolors=(0.84, 0.13, 0.13, 0.22),
                                         edgecolors=KOZ_COLOR, linewidths=1.6, hatch="////", zorder=_Z["koz"]))

    start = scenario.mission.start
    arrow_len = max(18.0, 0.06 * scenario.world.size_m)
    tip = (start.x + arrow_len * math.cos(start.yaw), start.y + arrow_len * math.sin(start.yaw))
    ax.add_patch(FancyArrowPatch((start.x, start.y), tip,
                                 arrowstyle="-|>,head_length=6,head_width=3.5", mutation_scale=1.0, lw=2.0,
                                 color=START_COLOR, zorder=_Z["start"], shrinkA=0, shrinkB=0))
    ax.plot([start.x], [start.y], marker="o", ms=9, mfc=START_COLOR, mec="black", mew=1.0, ls="none",
            zorder=_Z["start"] + 0.5)

    # --- labels (placed after the aspect is applied, so their extents are final) -------------------------
    ax.apply_aspect()
    placer = _LabelPlacer(ax, canvas.get_renderer())
    box = {"boxstyle": "round,pad=0.25", "fc": "white", "ec": "none", "alpha": 0.78}
    aoi_shapes = [shapely.Polygon(p) for p in aoi_polys]
    car_shapes = [shapely.Polygon(_car_corners(c)).buffer(1.0) for c in cars]
    car_tree = shapely.STRtree(car_shapes)
    start_zone = shapely.LineString([(start.x, start.y), tip]).buffer(4.0)
    koz_shapes = [shapely.Polygon(np.asarray(k.polygon, dtype=float)) for k in scenario.mission.kozs]
    for i, (aoi, poly) in enumerate(zip(scenario.mission.aois, aoi_polys)):
        others = [a for j, a in enumerate(aoi_shapes) if j != i] + koz_shapes + [start_zone]
        inside = [car_shapes[k] for k in car_tree.query(aoi_shapes[i], predicate="intersects")] if cars else []
        placer.place(_aoi_label(aoi, eoi_ids), _corner_candidates(poly), own=aoi_shapes[i], obstacles=others,
                     inside_obstacles=inside, fontsize=7.5, color=AOI_COLOR, linespacing=1.05, bbox=box,
                     fontweight="bold")
    for koz, poly in zip(scenario.mission.kozs, koz_polys):
        c = poly.mean(axis=0)
        cands: list[Anchor] = [(c, "center", "center", (0.0, 0.0), None)] + [
            (c, "center", va, (0.0, dy), None) for va, dy in (("bottom", 8.0), ("top", -8.0))]
        placer.place(koz.id, cands, fontsize=7.5, color=KOZ_COLOR, fontweight="bold", bbox=box)
    sx, sy = math.cos(start.yaw), math.sin(start.yaw)
    behind = np.array([start.x, start.y])
    placer.place("start", [  # behind the start, away from its heading arrow
        (behind, "right" if sx > 0 else "left", "center", (-8.0 if sx > 0 else 8.0, 0.0), None),
        (behind, "center", "top" if sy > 0 else "bottom", (0.0, -9.0 if sy > 0 else 9.0), None),
        (behind, "left", "bottom", (6.0, 6.0), None)],
                 fontsize=7.5, color="black", fontweight="bold", bbox=box)

    eoi_color = {e.id: EOI_RING_COLORS[i % len(EOI_RING_COLORS)] for i, e in enumerate(eois)}
    if show_truth:
        for eoi in eois:
            car_id = scenario.truth.get(eoi.id)
            if car_id is None:
                continue
            try:
                car = world.car(car_id)
            except KeyError:
                continue
            for edge, lw, z in (("black", 3.6, _Z["truth"] - 0.1), (eoi_color[eoi.id], 2.2, _Z["truth"])):
                ax.add_collection(EllipseCollection([TRUTH_RING_M], [TRUTH_RING_M], [0.0], units="xy",
                                                    offsets=[(car.x, car.y)], offset_transform=ax.transData,
                                                    facecolors="none", edgecolors=edge, linewidths=lw, zorder=z))
            p = np.array([car.x, car.y])
            placer.place(eoi.id, [(p, ha, va, (9.0 if ha == "left" else -9.0, 9.0 if va == "bottom" else -9.0), None)
                                  for va in ("bottom", "top") for ha in ("left", "right")],
                         fontsize=8, color="black", fontweight="bold",
                         bbox={"boxstyle": "round,pad=0.2", "fc": eoi_color[eoi.id], "ec": "black", "lw": 0.6,
                               "alpha": 0.9})

    # --- legends and title ------------------------------------------------------------------------------
    key: list[tuple[object, str]] = [
        (LegendPatch(fc=PATCH_COLORS["road"]), "road"),
        (LegendPatch(fc=PATCH_COLORS["sidewalk"]), "sidewalk"),
        (LegendPatch(fc=PATCH_COLORS["driveway"]), "driveway"),
        (LegendPatch(fc=_rgb((104, 70, 52)), ec=HOUSE_EDGE, lw=0.45), "house (roof colour)"),
        (LegendPatch(fc=_rgb((46, 96, 40)), ec="none"), "hedge / fence"),
        (Line2D([], [], ls="none", marker="o", ms=10, mfc=(0.23, 0.44, 0.17, 0.42), mec=(0.12, 0.30, 0.10, 0.55)),
         "tree canopy"),
        (Rectangle((0, 0), 1, 1, fc="#9ea2a8", ec="black", lw=SEDAN_LW), "sedan (thin outline)"),
        (Rectangle((0, 0), 1, 1, fc="#9ea2a8", ec="black", lw=SUV_LW), "SUV (thick outline)"),
        (LegendPatch(fc=(0.12, 0.31, 0.82, 0.07), ec=AOI_COLOR, lw=2.0), "AOI (EOI priors)"),
        (LegendPatch(fc=(0.84, 0.13, 0.13, 0.22), ec=KOZ_COLOR, lw=1.4, hatch="////"), "keep-out zone"),
        (Line2D([], [], ls="none", marker="o", ms=8, mfc=START_COLOR, mec="black"), "start (arrow: heading)"),
    ]
    leg_map = ax.legend([h for h, _ in key], [t for _, t in key], loc="lower left", bbox_to_anchor=(1.02, 0.0),
                        fontsize=8, title="map key", title_fontsize=9, frameon=True, borderaxespad=0.0,
                        handlelength=2.2)
    ax.add_artist(leg_map)

    eoi_handles, eoi_texts = [], []
    for eoi in eois:
        swatch = _eoi_swatch(eoi.description)
        handles = []
        if swatch is not None:
            handles.append(Rectangle((0, 0), 1, 1, fc=swatch[0], ec="black", lw=swatch[1]))
        if show_truth:
            handles.append(Line2D([], [], ls="none", marker="o", ms=10, mfc="none", mec=eoi_color[eoi.id], mew=2.4))
        if not handles:
            handles.append(LegendPatch(fc="none", ec="none"))
        eoi_handles.append(tuple(handles))
        eoi_texts.append(_legend_text(f"{eoi.id}: {eoi.description}"))
    ax.legend(eoi_handles, eoi_texts, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8,
              title="EOIs (true car ringed)" if show_truth else "EOIs", title_fontsize=9, frameon=True,
              borderaxespad=0.0, handler_map={tuple: HandlerTuple(ndivide=None, pad=0.4)}, handlelength=2.6)

    w = scenario.world
    m = scenario.mission
    ax.set_title(f"Scenario seed {w.seed}  \u2014  weather: {w.weather}, time of day: {w.time_of_day}\n"
                 f"{w.size_m:g} m \u00d7 {w.size_m:g} m, {_count(len(layout.houses), 'house')}, "
                 f"{_count(len(world.cars), 'car')}, {_count(len(m.aois), 'AOI')}, {_count(len(m.kozs), 'KOZ')}, "
                 f"time limit {m.time_limit_s:g} s, altitude {m.altitude_m:g} m"
                 + ("  [ground truth shown]" if show_truth else "") + title_extra,
                 fontsize=10, loc="left")
    if overlay is not None:
        overlay(ax, dict(eoi_color))
    return _save_atomic(canvas, out)


def _save_atomic(canvas: FigureCanvasAgg, out: Path) -> Path:
    return atomic_write(out, canvas.print_png)
