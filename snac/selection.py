"""AOI Selection: which AOIs to visit, in which order and for how long, as a constraint-optimisation model.

The model (the same in `solve_cpsat` and in `models/selection.mzn`). AOIs i = 1..n, node 0 is the UAV.

    data    H        remaining time (s)
            T_i      time to sweep the unseen part of AOI i (s), from the coverage stage
            m_i      expected number of unreported EOIs in AOI i: sum over them of the belief map's P(e in i)
                     (with the world model's `stop_gain`, plus each reported EOI's chance of being there instead),
                     times the coverage stage's revisit factor (below 1 after sweeps of ground seen before)
            r_i      = round(S m_i / T_i), the discovery rate in 1/S EOI per second (S = 10^4)
            q_i      = round(Q m_i), the AOI's weight in the earliness term (Q = 10^3)
            d_ij     travel time from i to j around the KOZs (s; d_0j from the UAV)
    vars    v_i in {0, 1}     AOI i is visited
            x_ij in {0, 1}    j is visited right after i (a path from node 0; the return arc to 0 is free)
            t_i in [0, T_i]   exploration time of AOI i (>= 1 when visited, 0 when not)
            s_i in [0, H]     when the exploration of AOI i starts (0 when not visited)
    s.t.    the x_ij form one circuit through node 0 and the visited AOIs (CP-SAT `AddCircuit`,
            MiniZinc `subcircuit`); x_0j -> s_j = d_0j; x_ij -> s_j = s_i + t_i + d_ij; s_i + t_i <= H;
            and, implied by those but a much stronger bound: sum_i t_i + sum_{i, j > 0} d_ij x_ij <= H
    lexicographic objective
            1. max  F = sum_i r_i t_i        the expected number of EOIs found within H (times S)
            2. min  E = sum_i q_i s_i        then the earliest: AOIs holding more expected EOIs are
                                             explored sooner (a weighted-completion-time order)

EOIs lie uniformly in an AOI, so exploring it for t_i finds m_i t_i / T_i of them in expectation. The
first objective is the paper's ("maximise the likelihood of detecting EOIs within the allocated time"),
the second replaces its "minimising travel time": among the plans that find as many EOIs, travel and
detours are paid through the starts they delay, weighted by what waits there. Both are linear, so the
solvers prove small instances optimal: `solve_cpsat` solves (1), then (2) with F fixed at its optimum;
`solve_minizinc` runs the model file twice the same way. An instance's `objective(route)` is (F, -E),
compared as a tuple.

`solve_greedy` (the fallback when no solver answers in time, and the "+ AOI selection" row of Table IV)
visits next the AOI with the most expected EOIs per second of travel and sweep, each swept whole.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol

from .stages import AOIVisit
from .state import PlanningState

log = logging.getLogger("snac")

#: Discovery rates are integers in units of 1/S EOI per second.
RATE_SCALE = 10_000
#: Earliness weights are integers in units of 1/Q EOI.
WEIGHT_SCALE = 1_000
#: An AOI whose expected number of unreported EOIs is below this is not worth a visit.
MIN_MASS = 1e-3
#: The MiniZinc model (the same as `solve_cpsat`'s).
MODEL_FILE = Path(__file__).with_name("models") / "selection.mzn"

SolverName = Literal["cpsat", "minizinc", "greedy"]


@dataclass(frozen=True)
class SelectionProblem:
    """One instance of the model: the candidate AOIs, their masses and sweep times, travel times, the horizon."""

    aoi_ids: tuple[str, ...]
    mass: tuple[float, ...]
    sweep_s: tuple[int, ...]
    travel_s: tuple[tuple[int, ...], ...]  # (n + 1) x (n + 1); row and column 0 are the UAV
    horizon_s: int

    def __post_init__(self) -> None:
        n = len(self.aoi_ids)
        if len(self.mass) != n or len(self.sweep_s) != n:
            raise ValueError(f"SelectionProblem: {n} AOIs but {len(self.mass)} masses and {len(self.sweep_s)} "
                             f"sweep times")
        if len(self.travel_s) != n + 1 or any(len(row) != n + 1 for row in self.travel_s):
            raise ValueError(f"SelectionProblem: travel_s must be {n + 1} x {n + 1} (row 0: the UAV)")
        if self.horizon_s < 0 or any(t < 0 for t in self.sweep_s) or any(m < 0 for m in self.mass) or \
                any(v < 0 for row in self.travel_s for v in row):
            raise ValueError("SelectionProblem: times and masses must be >= 0")

    @property
    def rates(self) -> tuple[int, ...]:
        """r_i: the integer discovery rate of each AOI (0 for an AOI with nothing left to sweep)."""
        return tuple(int(round(RATE_SCALE * m / t)) if t > 0 else 0 for m, t in zip(self.mass, self.sweep_s))

    @property
    def weights(self) -> tuple[int, ...]:
        """q_i: the integer earliness weight of each AOI."""
        return tuple(int(round(WEIGHT_SCALE * m)) for m in self.mass)

    def objective(self, route: Sequence[tuple[int, int]]) -> tuple[int, int]:
        """The model's objective (F, -E) for a route of (AOI index, exploration seconds), flown in order from
        the UAV; raises ValueError for a route the model does not allow."""
        r, q = self.rates, self.weights
        here, clock, found, early, seen = 0, 0, 0, 0, set()
        for i, t in route:
            if not 0 <= i < len(self.aoi_ids) or i in seen:
                raise ValueError(f"route: AOI index {i} is unknown or repeated")
            if not 1 <= t <= self.sweep_s[i]:
                raise ValueError(f"route: {t} s in AOI {self.aoi_ids[i]} (1 to {self.sweep_s[i]})")
            seen.add(i)
            start = clock + self.travel_s[here][i + 1]
            if start + t > self.horizon_s:
                raise ValueError(f"route: AOI {self.aoi_ids[i]} ends at {start + t} s, after the horizon")
            found += r[i] * t
            early += q[i] * start
            here, clock = i + 1, start + t
        return found, -early


@dataclass(frozen=True)
class SelectionResult:
    """A solved instance: the route as (AOI index, seconds), its objective, who solved it and how."""

    route: tuple[tuple[int, int], ...]
    objective: tuple[int, int]
    solver: SolverName
    status: str  # "optimal", "feasible" (best within the time budget), "greedy" or "fallback: <why>"
    seconds: float

    def visits(self, problem: SelectionProblem) -> list[AOIVisit]:
        """The route as stage visits with their time budgets."""
        return [AOIVisit(problem.aoi_ids[i], float(t)) for i, t in self.route if t > 0]


def solve_greedy(problem: SelectionProblem) -> SelectionResult:
    """Visit next the AOI with the largest m_i / (travel + T_i), swept whole (or until the horizon)."""
    t0 = time.perf_counter()
    left = [i for i, r in enumerate(problem.rates) if r > 0]
    here, clock, route = 0, 0, []
    while left:
        def value(i: int) -> float:
            return problem.mass[i] / (problem.travel_s[here][i + 1] + problem.sweep_s[i])
        i = max(left, key=lambda k: (value(k), -k))
        left.remove(i)
        start = clock + problem.travel_s[here][i + 1]
        t = min(problem.sweep_s[i], problem.horizon_s - start)
        if t <= 0:
            continue
        route.append((i, t))
        here, clock = i + 1, start + t
    return SelectionResult(tuple(route), problem.objective(route), "greedy", "greedy", time.perf_counter() - t0)


def solve_cpsat(problem: SelectionProblem, time_limit_s: float = 1.0, deterministic_limit: float = 2.0,
                hint: SelectionResult | None = None) -> SelectionResult | None:
    """The model with OR-Tools CP-SAT, one worker so that results repeat, each of the two objectives within
    the budgets; None when it finds no solution in time."""
    from ortools.sat.python import cp_model

    t0 = time.perf_counter()
    n, H = len(problem.aoi_ids), problem.horizon_s
    r, q, d = problem.rates, problem.weights, problem.travel_s
    m = cp_model.CpModel()
    visit = [m.NewBoolVar(f"v{i}") for i in range(n)]
    t = [m.NewIntVar(0, min(problem.sweep_s[i], H), f"t{i}") for i in range(n)]
    s = [m.NewIntVar(0, H, f"s{i}") for i in range(n)]
    arcs: list[tuple[int, int, cp_model.IntVar]] = []
    empty = m.NewBoolVar("nothing")
    arcs.append((0, 0, empty))
    for i in range(n):
        arcs.append((i + 1, i + 1, visit[i].Not()))
        m.AddImplication(empty, visit[i].Not())
        m.Add(t[i] == 0).OnlyEnforceIf(visit[i].Not())
        m.Add(s[i] == 0).OnlyEnforceIf(visit[i].Not())
        m.Add(t[i] >= 1).OnlyEnforceIf(visit[i])
        m.Add(s[i] + t[i] <= H)
        if r[i] == 0 or d[0][i + 1] >= H:
            m.Add(visit[i] == 0)
        first = m.NewBoolVar(f"x0_{i}")
        arcs.append((0, i + 1, first))
        m.Add(s[i] == d[0][i + 1]).OnlyEnforceIf(first)
        arcs.append((i + 1, 0, m.NewBoolVar(f"x{i}_0")))
        for j in range(n):
            if i != j:
                x = m.NewBoolVar(f"x{i}_{j}")
                arcs.append((i + 1, j + 1, x))
                m.Add(s[j] == s[i] + t[i] + d[i + 1][j + 1]).OnlyEnforceIf(x)
    m.AddCircuit(arcs)
    # implied by the start times, but a much stronger bound: exploring and travelling fit in H
    m.Add(sum(t) + sum(d[a][b] * lit for a, b, lit in arcs if b != 0 and a != b) <= H)
    found = sum(r[i] * t[i] for i in range(n))
    early = sum(q[i] * s[i] for i in range(n))
    if hint is not None:
        for i, secs in hint.route:
            m.AddHint(visit[i], True)
            m.AddHint(t[i], secs)
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1
    solver.parameters.max_time_in_seconds = float(time_limit_s)
    solver.parameters.max_deterministic_time = float(deterministic_limit)
    m.Maximize(found)
    code1 = solver.Solve(m)
    if code1 not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None
    best = int(solver.Value(found))
    m.ClearHints()
    for i in range(n):
        m.AddHint(visit[i], bool(solver.Value(visit[i])))
        m.AddHint(t[i], int(solver.Value(t[i])))
        m.AddHint(s[i], int(solver.Value(s[i])))
    m.Add(found >= best)
    m.Minimize(early)
    code2 = solver.Solve(m)
    if code2 not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None
    chosen = sorted((solver.Value(s[i]), i) for i in range(n) if solver.Value(visit[i]))
    route = tuple((i, int(solver.Value(t[i]))) for _, i in chosen)
    optimal = code1 == cp_model.OPTIMAL and code2 == cp_model.OPTIMAL
    return SelectionResult(route, problem.objective(route), "cpsat", "optimal" if optimal else "feasible",
                           time.perf_counter() - t0)


def minizinc_solvers() -> list[str]:
    """The MiniZinc solvers this machine can run the model with, preferred first ([] when no `minizinc`)."""
    try:
        import minizinc
    except ImportError:
        return []
    try:
        driver = minizinc.default_driver
        if driver is None:
            return []
        solvers = [sol for group in driver.available_solvers().values() for sol in group]
    except Exception:  # noqa: BLE001 - a broken installation means: not available
        return []
    names = {sol.id.rsplit(".", 1)[-1] for sol in solvers} | {tag for sol in solvers for tag in sol.tags}
    return [name for name in ("chuffed", "gecode") if name in names]


def solve_minizinc(problem: SelectionProblem, solver: str | None = None,
                   time_limit_s: float = 5.0) -> SelectionResult | None:
    """The model file with MiniZinc (Chuffed when installed, else Gecode); None when no solution in time.
    Raises RuntimeError when no MiniZinc with a usable solver is installed."""
    import datetime

    try:
        import minizinc
    except ImportError as exc:
        raise RuntimeError("MiniZinc: the `minizinc` Python package is not installed") from exc
    names = minizinc_solvers()
    if not names:
        raise RuntimeError("MiniZinc: no `minizinc` binary with Chuffed or Gecode on PATH "
                           "(Debian/Ubuntu: apt-get install minizinc)")
    name = solver or names[0]
    t0 = time.perf_counter()
    n = len(problem.aoi_ids)
    data = {"n": n, "H": problem.horizon_s, "T": [min(v, problem.horizon_s) for v in problem.sweep_s],
            "r": list(problem.rates), "q": list(problem.weights), "d0": list(problem.travel_s[0][1:]),
            "d": [list(row[1:]) for row in problem.travel_s[1:]]}
    model = minizinc.Model(MODEL_FILE)
    limit = datetime.timedelta(seconds=time_limit_s)
    statuses = []
    min_found = 0
    res = None
    for phase in (1, 2):
        inst = minizinc.Instance(minizinc.Solver.lookup(name), model)
        for key, value in {**data, "phase": phase, "min_found": min_found}.items():
            inst[key] = value
        res = inst.solve(time_limit=limit)
        if res.solution is None:
            return None
        statuses.append(res.status)
        if phase == 1:
            min_found = int(res.objective)
    assert res is not None
    ts, ss, vs = res["t"], res["s"], res["visited"]
    route = tuple((i, int(ts[i])) for _, i in sorted((ss[i], i) for i in range(n) if vs[i]))
    status = "optimal" if all(st == minizinc.Status.OPTIMAL_SOLUTION for st in statuses) else "feasible"
    return SelectionResult(route, problem.objective(route), "minizinc", status, time.perf_counter() - t0)


class TravelTimes(Protocol):
    """Travel times around the KOZs: between the AOIs' entry points, and from a position to each."""

    def between(self, aoi_ids: Sequence[str], speed_mps: float) -> list[list[float]]: ...

    def from_point(self, position: tuple[float, float], aoi_ids: Sequence[str], speed_mps: float) -> list[float]: ...


class SweepTimes(Protocol):
    """A coverage stage that can say how long sweeping what is left of an AOI takes, and how much of the
    AOI's belief a sweep can still find (below 1 after sweeps of ground seen before)."""

    def sweep_time_s(self, aoi_id: str, state: PlanningState) -> float: ...

    def revisit_factor(self, aoi_id: str) -> float: ...


def build_problem(state: PlanningState, travel: TravelTimes, sweeps: SweepTimes,
                  min_mass: float = MIN_MASS) -> SelectionProblem:
    """The model's instance for a planning state: the AOIs still worth a visit, their data, the time left."""
    done, residual = state.reported_eois, state.residual or {}
    ids, masses, sweep = [], [], []
    for a in state.mission.aois:
        belief = state.beliefs.mass(a.id, without=done) + sum(r.get(a.id, 0.0) for r in residual.values())
        mass = belief * sweeps.revisit_factor(a.id)  # m_i
        if mass < min_mass:
            continue
        secs = sweeps.sweep_time_s(a.id, state)
        if secs <= 0:
            continue
        ids.append(a.id)
        masses.append(mass)
        sweep.append(max(1, int(math.ceil(secs))))
    between = travel.between(ids, state.speed_mps)
    start = travel.from_point(state.position, ids, state.speed_mps)
    n = len(ids)
    rows = [[0] + [int(math.ceil(v)) for v in start]]
    for i in range(n):
        rows.append([0] + [0 if i == j else int(math.ceil(between[i][j])) for j in range(n)])
    return SelectionProblem(tuple(ids), tuple(masses), tuple(sweep), tuple(tuple(r) for r in rows),
                            max(0, int(math.floor(state.time_left_s))))


class BeliefGreedy:
    """Selection: AOIs by expected EOIs per second of travel and sweep (the "+ AOI selection" row), each whole."""

    def __init__(self, travel: TravelTimes, sweeps: SweepTimes) -> None:
        self.travel = travel
        self.sweeps = sweeps

    def select(self, state: PlanningState) -> list[AOIVisit]:
        problem = build_problem(state, self.travel, self.sweeps)
        return [AOIVisit(problem.aoi_ids[i]) for i, _ in solve_greedy(problem).route]


class OptimisedSelection:
    """Selection: the constraint model, solved by CP-SAT (default; `time_limit_s` of deterministic time per
    objective, at most 5x that of wall time) or MiniZinc (`time_limit_s` per phase); the greedy route when
    the solver finds nothing in time or is missing (logged as a fallback)."""

    def __init__(self, travel: TravelTimes, sweeps: SweepTimes, solver: SolverName = "cpsat",
                 time_limit_s: float = 1.0) -> None:
        if solver not in ("cpsat", "minizinc", "greedy"):
            raise ValueError(f"solver: expected cpsat, minizinc or greedy, got {solver!r}")
        if not (math.isfinite(time_limit_s) and time_limit_s > 0):
            raise ValueError(f"time_limit_s: expected a finite number > 0, got {time_limit_s!r}")
        self.travel = travel
        self.sweeps = sweeps
        self.solver = solver
        self.time_limit_s = float(time_limit_s)
        self.last: SelectionResult | None = None
        if solver == "cpsat":  # its import (about 0.8 s) at construction, while a mission's sandbox worker starts
            try:
                from ortools.sat.python import cp_model  # noqa: F401
            except ImportError:
                pass  # solve() flies the greedy route and logs why

    def solve(self, problem: SelectionProblem) -> SelectionResult:
        """The best route for an instance: the solver's, never worse than the greedy one."""
        greedy = solve_greedy(problem)
        if self.solver == "greedy" or not problem.aoi_ids:
            return greedy
        why = "no solution in time"
        try:
            if self.solver == "cpsat":
                # the deterministic budget binds first, so that a replan repeats; the wall clock is a safety cap
                res = solve_cpsat(problem, 5.0 * self.time_limit_s, self.time_limit_s, hint=greedy)
            else:
                res = solve_minizinc(problem, time_limit_s=self.time_limit_s)
        except (ImportError, RuntimeError) as exc:
            res, why = None, str(exc)
        if res is None:
            log.warning("AOI selection: %s answered nothing (%s); flying the greedy route", self.solver, why)
            return SelectionResult(greedy.route, greedy.objective, "greedy", f"fallback: {why}", greedy.seconds)
        return res if res.objective >= greedy.objective else greedy

    def select(self, state: PlanningState) -> list[AOIVisit]:
        problem = build_problem(state, self.travel, self.sweeps)
        result = self.solve(problem)
        self.last = result
        return result.visits(problem)

