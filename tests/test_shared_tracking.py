"""Programs whose own trackers are in the same state share a frame's `track` call (`reasoner.executor`): each
gets the track ids its own tracker would have given, and a program that called it differently, or not at all,
goes on from its own state."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mission.descriptions import parse_description
from mission.generator import GeneratorRequest, generate_scenario
from neusis.flights import camera_frames, flight_poses
from reasoner.executor import ExecResult, Executor
from reasoner.program import EOIQuery, Program
from reasoner.sandbox_config import SandboxConfig
from reasoner.sandbox_tools import build_executor
from sim.simulator import BuiltinSimulator, SimConfig
from tools.toolkit import ToolConfig, ToolResources

QUERY = EOIQuery.from_description("e", parse_description("a red SUV"))
#: Cheap real tools: the classical detector, bbox-centre points, OC-SORT with its camera-motion compensation.
TOOLS = ToolConfig(backends={"find": "classical"})
FRAMES = 8
#: What the varying program does with the tracker in a frame: all detections, the first only, no call, or
#: copies of the detections (equal in value, other objects: not shared), or all of them asked twice.
MODES = ("all", "first", "none", "copies", "twice")


def program(pattern: tuple[str, ...] = ()) -> Program:
    """Tracks every detection; with a `pattern`, frame i's mode (`MODES`) instead. A candidate's detection is the
    one `find` gave, or the copy it tracked."""
    return Program(
        f"PATTERN = {pattern!r}\n"
        "def find_eoi(frame, query):\n"
        "    detections = find(frame, 'car')\n"
        "    mode = PATTERN[frame.index] if PATTERN else 'all'\n"
        "    if mode == 'none':\n"
        "        return []\n"
        "    if mode == 'first':\n"
        "        detections = detections[:1]\n"
        "    if mode == 'copies':\n"
        "        detections = [Detection(d.box, d.score, d.label) for d in detections]\n"
        "    tracks = track(frame, detections)\n"
        "    if mode == 'twice':\n"
        "        tracks = track(frame, detections)\n"
        "    ids = {t.detection: t.id for t in tracks}\n"
        "    return [Candidate(d, project_to_3d(frame, d, 'bbox_center'), track_id=ids.get(d))\n"
        "            for d in detections if any(t.detection is d for t in tracks)]\n")


@pytest.fixture(scope="module")
def frames():
    """Eight consecutive frames (20 m apart) of the scripted flight over evaluation scenario 50001, indexed 0-7:
    cars in view, and track ids that last several frames."""
    scenario = generate_scenario(GeneratorRequest(seed=50001))
    sim = BuiltinSimulator(SimConfig())
    sim.reset(scenario)
    out = list(camera_frames(sim, flight_poses(scenario)[40:40 + FRAMES], dt_s=0.5))
    sim.close()
    return out


def loaded(programs: dict[str, Program], trace: bool = False) -> Executor:
    """One executor with every program loaded (the real cheap tools, a budget no frame reaches)."""
    ex = build_executor(TOOLS, ToolResources(), SandboxConfig(time_budget_ms=20000, trace=trace))
    for key, prog in programs.items():
        assert ex.load(key, prog) is None
    return ex


def run_frame(ex: Executor, programs: dict[str, Program], frame) -> dict[str, ExecResult]:
    """Every program on the frame, in the order given; each must succeed."""
    ex.begin_frame(frame)
    out = {}
    for key in programs:
        res = out[key] = ex.run(key, frame, QUERY)
        assert res.ok, res.error
    return out


def fly(programs: dict[str, Program], frames) -> dict[str, list[tuple[tuple, bool]]]:
    """Every program on every frame, in the order given, in one executor: per program and frame, its candidates'
    track ids and its tracks in full (ids, boxes, ages, hits, frames unmatched, the detections' values), and
    whether its first `track` call was answered from another program's (trace)."""
    ex = loaded(programs, trace=True)
    out: dict[str, list] = {key: [] for key in programs}
    for frame in frames:
        for key, res in run_frame(ex, programs, frame).items():
            calls = [c for c in res.calls if c.tool == "track"]
            tracks = tuple((t.id, t.box, t.age, t.hits, t.time_since_update,
                            t.detection and (t.detection.box, t.detection.score, t.detection.label))
                           for c in calls[:1] for t in c.result)
            out[key].append(((tuple(c.track_id for c in res.candidates), tracks), bool(calls) and calls[0].shared))
    return out


def ids(flown: list[tuple[tuple, bool]]) -> list[tuple]:
    """Per frame, the candidates' track ids and the tracks in full."""
    return [i for i, _ in flown]


def test_identical_programs_share_every_call_and_get_their_own_trackers_ids(frames) -> None:
    alone = fly({"a": program()}, frames)["a"]
    first_ids = set(ids(alone)[0][0])
    assert sum(len(i) for i, _ in ids(alone)) > FRAMES  # cars detected: there is something to track
    assert any(set(i) & first_ids for i, _ in ids(alone)[1:])  # and ids that last
    together = fly({"a": program(), "b": program(), "c": program()}, frames)
    assert ids(together["a"]) == ids(together["b"]) == ids(together["c"]) == ids(alone)
    assert [s for _, s in together["a"]] == [False] * FRAMES
    assert [s for _, s in together["b"]] == [s for _, s in together["c"]] == [True] * FRAMES


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@example(pattern=("all", "twice", "all", "copies", "all", "all", "all", "all"), first=False)  # asks twice sharing
@given(pattern=st.lists(st.sampled_from(MODES), min_size=FRAMES, max_size=FRAMES).map(tuple),
       first=st.booleans())
def test_a_program_that_tracks_otherwise_gets_what_it_gets_alone(frames, pattern, first) -> None:
    """A program that tracks fewer detections, copies of them, or skips the tracker, or asks twice, in some frames
    (before or after the others in each frame): its tracks are those it gets alone, and so are the others'; it
    shares calls only until it first does otherwise (asking twice is not otherwise)."""
    alone = ids(fly({"v": program(pattern)}, frames)["v"])
    plain = ids(fly({"a": program()}, frames)["a"])
    order = {"v": program(pattern), "a": program(), "b": program()}
    if not first:
        order = {"a": order["a"], "v": order["v"], "b": order["b"]}
    together = fly(order, frames)
    assert ids(together["v"]) == alone
    assert ids(together["a"]) == ids(together["b"]) == plain
    diverged = next((i for i, m in enumerate(pattern) if m not in ("all", "twice")), FRAMES)
    expected = [i < diverged for i, m in enumerate(pattern) if m != "none"]
    shared_v = [s for (_, s), m in zip(together["v"], pattern) if m != "none"]
    if first:  # nobody has called yet in the frame: the first caller computes
        assert shared_v == [False] * len(shared_v)
        assert [s for _, s in together["a"]] == [i < diverged for i in range(FRAMES)]
    else:
        assert shared_v == expected


@pytest.mark.parametrize("diverges", [FRAMES // 2, 1])
def test_a_snapshot_restores_each_programs_tracker_on_its_own(frames, diverges: int) -> None:
    """The run-ahead snapshot taken after frame 4 of 8, put back, and the frames after it flown again, with three
    programs of which one tracks only the first detection from frame `diverges` on: from the snapshot (4), when
    their trackers were in one state and it is the others' no more after it; or from before (1), when its tracker
    was in a state of its own at the snapshot. Each program gets what it got before, and what it gets alone."""
    half = FRAMES // 2
    pattern = ("all",) * diverges + ("first",) * (FRAMES - diverges)
    programs = {"a": program(), "v": program(pattern), "b": program()}
    ex = loaded(programs)

    def run(frame) -> dict[str, tuple]:
        return {key: tuple(c.track_id for c in res.candidates) for key, res in run_frame(ex, programs, frame).items()}

    for frame in frames[:half]:
        run(frame)
    saved = ex.snapshot()
    first = [run(frame) for frame in frames[half:]]
    ex.restore(saved)
    again = [run(frame) for frame in frames[half:]]
    assert again == first
    alone_v = [cands for cands, _ in ids(fly({"v": program(pattern)}, frames)["v"])[half:]]
    alone_a = [cands for cands, _ in ids(fly({"a": program()}, frames)["a"])[half:]]
    assert [f["v"] for f in again] == alone_v
    assert [f["a"] for f in again] == [f["b"] for f in again] == alone_a
    assert any(f["v"] != f["a"] for f in again)  # the program that tracks otherwise got other ids
