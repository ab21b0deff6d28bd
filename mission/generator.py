"""The scenario generator: AOIs with priors, KOZs between them, unambiguous EOIs and distractors."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.strtree import STRtree

from .checks import check_scenario
from .compound import CompoundDescription, compound_description
from .geometry import OrientedBox, world_bounds
from .layout import CAR_DIMENSIONS, CarSpec, Layout, ParkingSlot, generate_layout
from .schema import AOI, EOI, KOZ, Car, Mission, Scenario, Start, TimeOfDay, Weather, World
from .vocabulary import CAR_COLORS, CAR_TYPES, NEIGHBOUR_COLORS, describe

#: Seed ranges: training data, the project's evaluation suites, and reserved.
TRAINING_SEEDS = range(0, 50000)
EVALUATION_SEEDS = range(50000, 60000)
RESERVED_SEEDS_FROM = 60000

EOI_RANGE = (1, 4)
AOI_RANGE = (2, 6)
KOZ_RANGE = (0, 4)
SIZE_RANGE_M = (200.0, 2000.0)


class GenerationError(RuntimeError):
    """The generator could not satisfy the request (e.g. too many AOIs for the world size)."""


@dataclass(frozen=True)
class GeneratorRequest:
    """What to generate; None counts are drawn from the seed within the allowed ranges."""

    seed: int
    weather: Weather = "clear"
    time_of_day: TimeOfDay = "day"
    n_eois: int | None = None
    n_aois: int | None = None
    n_kozs: int | None = None
    size_m: float = 500.0
    compound: bool = False  # descriptions with disjunction, negation and synonyms (`mission.compound`)

    def __post_init__(self) -> None:
        if not 0 <= self.seed < 2**32:
            raise ValueError(f"seed: {self.seed} is outside [0, 2^32)")
        for name, value, (lo, hi) in (("eois", self.n_eois, EOI_RANGE), ("aois", self.n_aois, AOI_RANGE),
                                      ("kozs", self.n_kozs, KOZ_RANGE)):
            if value is not None and not lo <= value <= hi:
                raise ValueError(f"{name}: {value} is outside [{lo}, {hi}]")
        if not (math.isfinite(self.size_m) and SIZE_RANGE_M[0] <= self.size_m <= SIZE_RANGE_M[1]):
            raise ValueError(f"size: {self.size_m} m is outside [{SIZE_RANGE_M[0]:g}, {SIZE_RANGE_M[1]:g}] m")


def _type_word(rng: np.random.Generator, car_type: str) -> str:
    if car_type == "suv":
        return "sport utility vehicle" if rng.random() < 0.15 else "SUV"
    return "sedan"


class _Placer:
    """Places explicit cars on free parking slots (or free ground) without collisions."""

    def __init__(self, rng: np.random.Generator, layout: Layout) -> None:
        self.rng = rng
        self.layout = layout
        self.free = list(layout.free_slots)
        self.placed: list[CarSpec] = []
        self._gen_index = STRtree([c.footprint() for c in layout.cars]) if layout.cars else None

    def _clear(self, fp: Polygon) -> bool:
        if self._gen_index is not None and len(self._gen_index.query(fp.buffer(0.4), predicate="intersects")):
            return False
        if any(fp.buffer(0.4).intersects(c.footprint()) for c in self.placed):
            return False
        return self.layout.solid_at(fp) is None and self.layout.house_at(fp) is None

    def place(self, car_type: str, color: str, inside: Polygon | None, outside: Polygon | None) -> CarSpec | None:
        """A car of this type and colour on a free slot within `inside` and clear of `outside`."""
        length, width, _ = CAR_DIMENSIONS[car_type]
        order = self.rng.permutation(len(self.free))
        for i in order:
            s: ParkingSlot = self.free[int(i)]
            fp = OrientedBox(s.x, s.y, s.yaw, length, width).polygon()
            if inside is not None and not inside.contains(fp):
                continue
            if outside is not None and outside.intersects(fp):
                continue
            if self._clear(fp):
                self.free.pop(int(i))
                return self._add(car_type, color, s.x, s.y, s.yaw)
        region = inside if inside is not None else world_bounds(self.layout.size_m).buffer(-10)
        x0, y0, x1, y1 = region.bounds
        for _ in range(300):  # no free slot: park on open ground
            x, y = self.rng.uniform(x0, x1), self.rng.uniform(y0, y1)
            yaw = self.rng.uniform(-math.pi, math.pi)
            fp = OrientedBox(x, y, yaw, length, width).polygon()
            if region.contains(fp) and (outside is None or not outside.intersects(fp)) and self._clear(fp):
                return self._add(car_type, color, x, y, yaw)
        return None

    def _add(self, car_type: str, color: str, x: float, y: float, yaw: float) -> CarSpec:
        car = CarSpec(f"tmp{len(self.placed)}", car_type, color, round(float(x), 2), round(float(y), 2),
                      round(math.remainder(float(yaw), 2 * math.pi), 3))
        self.placed.append(car)
        return car


def _place_aois(rng: np.random.Generator, n: int, size_m: float) -> list[Polygon] | None:
    inner = world_bounds(size_m).buffer(-8.0, join_style="mitre")
    polys: list[Polygon] = []
    scale = min(1.0, size_m / 500.0)  # AOIs are 55-110 m across in a 500 m world, smaller in smaller ones
    for _ in range(400):
        if len(polys) == n:
            return polys
        w, h = rng.uniform(55.0, 110.0) * scale, rng.uniform(55.0, 110.0) * scale
        yaw = rng.uniform(-0.4, 0.4) if rng.random() < 0.5 else 0.0
        half = size_m / 2 - 60.0 * scale
        box = OrientedBox(rng.uniform(-half, half), rng.uniform(-half, half), yaw, w, h)
        poly = Polygon([(round(float(x), 1), round(float(y), 1)) for x, y in box.corners()])
        if inner.contains(poly) and all(poly.distance(p) > 25.0 * scale for p in polys):
            polys.append(poly)
    return None


def _place_start(rng: np.random.Generator, size_m: float, aois: list[Polygon], layout: Layout,
                 altitude_m: float) -> Start | None:
    """A hover start at cruise altitude near a world edge, clear of AOIs and of anything standing."""
    h = size_m / 2 - 8.0
    for _ in range(200):
        side = int(rng.integers(4))
        s = rng.uniform(-h, h)
        x, y = [(s, -h), (h, s), (s, h), (-h, s)][side]
        spot = Point(x, y)
        if all(p.distance(spot) > 15.0 for p in aois) and layout.solid_at(spot.buffer(3.0)) is None:
            return Start(x=round(float(x), 1), y=round(float(y), 1), z=altitude_m,
                         yaw=round(math.atan2(-y, -x), 3))
    return None


def _place_kozs(rng: np.random.Generator, n: int, aois: list[Polygon], start: Start,
                size_m: float) -> list[Polygon] | None:
    inner = world_bounds(size_m).buffer(-2.0, join_style="mitre")
    start_pt = Point(start.x, start.y)
    kozs: list[Polygon] = []
    pairs = [(i, j) for i in range(len(aois)) for j in range(i + 1, len(aois))]
    for attempt in range(600):
        if len(kozs) == n:
            return kozs
        between = attempt < 400 and rng.random() < 0.8
        if between:
            i, j = pairs[int(rng.integers(len(pairs)))]
            a, b = aois[i].centroid, aois[j].centroid
            d = math.atan2(b.y - a.y, b.x - a.x)
            t = rng.uniform(0.35, 0.65)
            cx, cy = a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)
            box = OrientedBox(cx, cy, d + math.pi / 2, rng.uniform(30.0, 70.0), rng.uniform(12.0, 28.0))
        else:
            half = size_m / 2 - 30.0
            box = OrientedBox(rng.uniform(-half, half), rng.uniform(-half, half), rng.uniform(0, math.pi),
                              rng.uniform(20.0, 60.0), rng.uniform(12.0, 40.0))
        poly = Polygon([(round(float(x), 1), round(float(y), 1)) for x, y in box.corners()])
        if not inner.contains(poly) or poly.distance(start_pt) < 20.0:
            continue
        if any(poly.distance(p) < 6.0 for p in aois) or any(poly.distance(k) < 5.0 for k in kozs):
            continue
        kozs.append(poly)
    return None


def _priors(rng: np.random.Generator, n_aois: int) -> dict[int, float]:
    """A prior over AOIs with 1-3 non-zero entries, in steps of 0.05, summing to 1."""
    k = int(rng.integers(1, min(n_aois, 3) + 1))
    chosen = sorted(int(i) for i in rng.choice(n_aois, size=k, replace=False))
    w = rng.dirichlet(np.full(k, 1.5))
    steps = np.maximum(1, np.round(w * 20)).astype(int)
    steps[int(np.argmax(steps))] += 20 - int(steps.sum())
    if steps.min() < 1:  # rounding took the largest below one step: fall back to equal shares
        steps = np.full(k, 20 // k)
        steps[0] += 20 - int(steps.sum())
    return {i: round(float(s) / 20, 2) for i, s in zip(chosen, steps)}


def _compounds(rng: np.random.Generator, picks: list[tuple[str, str]],
               taken: set[tuple[str, str]]) -> list[CompoundDescription] | None:
    """A compound description per picked (type, colour), no two matching a common pair and none matching a
    car already in the AOIs; None when some pick has none."""
    used: set[tuple[str, str]] = set(picks)
    out: list[CompoundDescription] = []
    for pick in picks:
        allowed = frozenset((t, c) for t in CAR_TYPES for c in CAR_COLORS
                            if (t, c) not in taken and ((t, c) == pick or (t, c) not in used))
        d = compound_description(rng, pick[0], pick[1], allowed)
        if d is None:
            return None
        used |= d.pairs
        out.append(d)
    return out


def _place_in_prior(rng: np.random.Generator, placer: _Placer, aois: list[Polygon], prior: dict[int, float],
                    pair: tuple[str, str]) -> bool:
    """Park a car of `pair` in one of the AOIs an EOI's prior names."""
    keys = list(prior)
    where = aois[keys[int(rng.integers(len(keys)))]]
    return placer.place(pair[0], pair[1], inside=where, outside=None) is not None


def generate_scenario(request: GeneratorRequest) -> Scenario:
    """A valid scenario for the request; the same request gives the same scenario, bit for bit."""
    rng = np.random.default_rng([request.seed, 0x5CE7])
    layout = generate_layout(request.seed, request.size_m)
    n_eois = request.n_eois or int(rng.integers(EOI_RANGE[0], EOI_RANGE[1] + 1))
    n_aois = request.n_aois or int(rng.integers(AOI_RANGE[0], AOI_RANGE[1] + 1))
    n_kozs = request.n_kozs if request.n_kozs is not None else int(rng.integers(KOZ_RANGE[0], KOZ_RANGE[1] + 1))
    for _ in range(60):
        scenario = _attempt(rng, request, layout, n_eois, n_aois, n_kozs)
        if scenario is not None:
            check_scenario(scenario, layout)
            return scenario
    raise GenerationError(f"could not place {n_aois} AOIs, {n_kozs} KOZs and {n_eois} unambiguous EOIs "
                          f"in a {request.size_m:g} m world with seed {request.seed}")


def _attempt(rng: np.random.Generator, req: GeneratorRequest, layout: Layout, n_eois: int, n_aois: int,
             n_kozs: int) -> Scenario | None:
    aois = _place_aois(rng, n_aois, req.size_m)
    if aois is None:
        return None
    start = _place_start(rng, req.size_m, aois, layout, Mission.model_fields["altitude_m"].default)
    if start is None:
        return None
    kozs = _place_kozs(rng, n_kozs, aois, start, req.size_m)
    if kozs is None:
        return None
    all_aois = shapely.union_all(aois)
    taken = {(c.type, c.color) for c in layout.cars if c.footprint().intersects(all_aois)}
    combos = [(t, c) for t in CAR_TYPES for c in CAR_COLORS if (t, c) not in taken]
    if len(combos) < n_eois:
        return None
    picks = [combos[int(i)] for i in rng.choice(len(combos), size=n_eois, replace=False)]
    compounds = _compounds(rng, picks, taken) if req.compound else None
    if req.compound and compounds is None:
        return None
    eoi_combos = set(picks) if compounds is None else set().union(*(d.pairs for d in compounds))
    placer = _Placer(rng, layout)
    priors = [_priors(rng, n_aois) for _ in range(n_eois)]
    truth_cars: list[CarSpec] = []
    for (car_type, color), prior in zip(picks, priors):
        keys = list(prior)
        home = keys[int(rng.choice(len(keys), p=np.array([prior[k] for k in keys])))]
        car = placer.place(car_type, color, inside=aois[home], outside=None)
        if car is None:
            return None
        truth_cars.append(car)
    for k, ((car_type, color), prior) in enumerate(zip(picks, priors)):
        for _ in range(int(rng.integers(1, 3))):  # same type and colour, outside every AOI
            if placer.place(car_type, color, inside=None, outside=all_aois.buffer(3.0)) is None:
                return None
        near = [(t, color) for t in CAR_TYPES if t != car_type]
        near += [(car_type, c) for c in NEIGHBOUR_COLORS[color]]
        if compounds is not None:  # what a wrong reading of the description picks comes first
            misread = [m for m in compounds[k].misreadings if m not in eoi_combos]
            if misread and not _place_in_prior(rng, placer, aois, prior, misread[int(rng.integers(len(misread)))]):
                return None
        near = [n for n in near if n not in eoi_combos]
        for i in rng.permutation(len(near))[: int(rng.integers(1, 4))]:
            if not _place_in_prior(rng, placer, aois, prior, near[int(i)]):
                return None
    # neutral ids, in random order, so that an id reveals nothing about the truth
    order = rng.permutation(len(placer.placed))
    names = {placer.placed[int(k)].id: f"x{n + 1:02d}" for n, k in enumerate(order)}
    cars = sorted((Car(id=names[c.id], type=c.type, color=c.color, x=c.x, y=c.y, yaw=c.yaw)  # type: ignore[arg-type]
                   for c in placer.placed), key=lambda c: c.id)
    texts = ([describe(color, t, _type_word(rng, t)) for t, color in picks] if compounds is None
             else [d.text for d in compounds])
    eois = [EOI(id=f"eoi{i + 1}", description=text) for i, text in enumerate(texts)]
    aoi_models = [AOI(id=f"aoi{i + 1}", polygon=[(x, y) for x, y in p.exterior.coords[:-1]],
                      priors={f"eoi{e + 1}": priors[e][i] for e in range(n_eois) if i in priors[e]})
                  for i, p in enumerate(aois)]
    koz_models = [KOZ(id=f"koz{i + 1}", polygon=[(x, y) for x, y in p.exterior.coords[:-1]])
                  for i, p in enumerate(kozs)]
    mission = Mission(start=start, eois=eois, aois=aoi_models, kozs=koz_models)
    world = World(seed=req.seed, size_m=req.size_m, weather=req.weather, time_of_day=req.time_of_day, cars=cars)
    truth = {f"eoi{i + 1}": names[c.id] for i, c in enumerate(truth_cars)}
    return Scenario(mission=mission, world=world, truth=truth)
