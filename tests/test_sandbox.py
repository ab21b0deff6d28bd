"""The in-process sandbox: it leaves the caller's SIGALRM handler alone, and its trial doubles follow the tool API."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator

import pytest

from mission.descriptions import parse_description
from mission.frame import Frame
from reasoner import EOIQuery, Program, Sandbox, SandboxConfig
from reasoner.doubles import contract_doubles
from tools.registry import Registry, ToolSpec
from tools.types import Detection

REGISTRY = Registry.discover()
TOOLS = sorted(REGISTRY.tools)
QUERY = EOIQuery.from_description("e", parse_description("a red SUV"))
SPIN = "def find_eoi(frame, query):\n    while True:\n        pass\n"
D = "Detection((0.0, 0.0, 10.0, 10.0), 0.5, 'car')"


def program(*lines: str) -> Program:
    return Program("def find_eoi(frame, query):\n" + "".join(f"    {line}\n" for line in lines) + "    return []\n")


@pytest.fixture()
def own_alarm() -> Iterator[object]:
    """A SIGALRM handler of the caller's, installed for the test and replaced by the original after it."""

    def handler(signum: int, frame: object) -> None:
        pass

    original = signal.signal(signal.SIGALRM, handler)
    yield handler
    signal.signal(signal.SIGALRM, original)


@pytest.fixture(scope="module")
def sandbox() -> Iterator[Sandbox]:
    with Sandbox(config=SandboxConfig(isolation="none", time_budget_ms=300)) as sb:
        yield sb


# ------------------------------------------------------------------------------------ signals

def test_an_in_process_sandbox_leaves_the_callers_alarm_handler_in_place(own_alarm, real_frame) -> None:
    sb = Sandbox(config=SandboxConfig(isolation="none", time_budget_ms=300))
    assert signal.getsignal(signal.SIGALRM) is own_alarm
    assert sb.load({"good": program("x = len(query.colors)"), "spin": Program(SPIN)}) == {"good": None, "spin": None}
    assert signal.getsignal(signal.SIGALRM) is own_alarm
    ok, spun = sb.run_frame(real_frame, [("good", QUERY), ("spin", QUERY)])
    assert ok.ok and spun.error is not None and spun.error.kind == "timeout"  # the budget still holds
    assert signal.getsignal(signal.SIGALRM) is own_alarm
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
    assert sb.trial(Program(SPIN), QUERY).error.kind == "timeout"
    assert signal.getsignal(signal.SIGALRM) is own_alarm
    sb.close()
    assert signal.getsignal(signal.SIGALRM) is own_alarm


# ------------------------------------------------------------------------------------ doubles

def test_every_api_tool_with_a_backend_has_a_double() -> None:
    needing = {name for name, spec in REGISTRY.tools.items() if not spec.implemented}
    assert needing and set(contract_doubles(REGISTRY.tools)) == needing


@pytest.mark.parametrize("call, message", [
    ("find(frame, 3)", "find: 'object_name' must be str, got int"),
    ("find('frame', 'car')", "find: 'frame' must be Frame, got str"),
    ("find(frame)", "missing a required argument: 'object_name'"),
    ("find(frame, 'car', 'extra')", "too many positional arguments"),
    ("segment(frame, 'car')", "segment: 'detection' must be Detection, got str"),
    (f"classify_object_types(frame, {D}, 'suv')", "'types' must be list[str], got str"),
    (f"classify_object_attributes(frame, {D}, [1])", "'attributes' must be list[str], got list"),
    (f"classify_object_attributes(frame, {D}, [])", "needs a non-empty list of labels"),
    ("track(frame, [1, 2])", "track: 'detections' must be list[Detection], got list"),
    ("project_to_3d(frame, 'car')", "'target' must be Mask | Detection, got str"),
    (f"project_to_3d(frame, {D}, 2)", "'method' must be str | None, got int"),
    (f"project_to_3d(frame, {D}, 'nearest')", "unknown method 'nearest'"),
])
def test_the_trial_doubles_check_arguments_against_the_tool_signatures(sandbox: Sandbox, call: str, message: str) -> None:
    error = sandbox.trial(program(f"x = {call}"), QUERY).error
    assert error is not None and error.kind == "tool" and message in error.message, error


def test_well_typed_calls_get_plausible_values(sandbox: Sandbox) -> None:
    code = program("ds = find(frame, query.object_name)",
                   "assert len(ds) == 2 and all(isinstance(d, Detection) for d in ds)",
                   "m = segment(frame, ds[0])",
                   "labels = classify_object_attributes(frame, ds[0], ('red', 'blue'))",
                   "assert labels['red'] == 0.5",
                   "ts = track(frame, tuple(ds))",
                   "assert [t.id for t in ts] == [1, 2] and ts[0].detection == ds[0]",
                   "p = project_to_3d(frame, m, 'bbox_center')",
                   "assert isinstance(p, Point3D) and p.method == 'bbox_center'",
                   "assert project_to_3d(frame, ds[1]).method == 'pointcloud'")
    result = sandbox.trial(code, QUERY)
    assert result.ok, result.error


def test_a_double_follows_its_tools_signature() -> None:
    def find(frame: Frame, object_name: str, limit: int = 5) -> list[Detection]:
        """A find with one more parameter."""

    [double] = contract_doubles({"find": ToolSpec("find", find, "neural", False)}).values()
    with pytest.raises(TypeError, match="'limit' must be int, got str"):
        double(object.__new__(Frame), "car", "five")
    with pytest.raises(TypeError, match="unexpected keyword argument 'top'"):
        double(object.__new__(Frame), "car", top=1)


# ------------------------------------------------------------------------------------- worker

def test_the_worker_module_starts_cleanly_as_its_own_entry_point(capfd) -> None:
    with Sandbox(config=SandboxConfig()) as sb:
        assert sb.load({"p": program()}) == {"p": None} and sb.worker_pid is not None
    assert "Warning" not in capfd.readouterr().err  # e.g. runpy's "found in sys.modules ... prior to execution"


@pytest.mark.skipif(not os.path.exists("/proc/self/environ"), reason="reads the worker's environment from /proc")
def test_the_worker_keeps_its_libraries_idle_threads_off_the_cores(monkeypatch) -> None:
    """OpenMP waits passively and OpenCV runs in the calling thread (its pool's idle threads spin in sched_yield),
    unless the caller's environment says otherwise."""
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    monkeypatch.setenv("OPENCV_FOR_THREADS_NUM", "3")
    with Sandbox(config=SandboxConfig()) as sb:
        assert sb.load({"p": program()}) == {"p": None} and sb.worker_pid is not None
        with open(f"/proc/{sb.worker_pid}/environ", "rb") as fh:
            env = dict(kv.split(b"=", 1) for kv in fh.read().split(b"\0") if b"=" in kv)
    assert env[b"OMP_WAIT_POLICY"] == b"PASSIVE" and env[b"OPENCV_FOR_THREADS_NUM"] == b"3"
    monkeypatch.delenv("OPENCV_FOR_THREADS_NUM")
    with Sandbox(config=SandboxConfig()) as sb:
        sb.load({"p": program()})
        with open(f"/proc/{sb.worker_pid}/environ", "rb") as fh:
            assert b"OPENCV_FOR_THREADS_NUM=1" in fh.read().split(b"\0")


def test_a_worker_started_ahead_is_adopted_or_ended(real_frame) -> None:
    """A `WorkerLaunch` becomes the sandbox's worker at its first request (no second process is started); one
    that no sandbox adopts, or that an in-process sandbox is given, is ended with its socket folder."""
    from pathlib import Path

    from reasoner import WorkerLaunch

    launch = WorkerLaunch()
    with Sandbox(config=SandboxConfig(), launch=launch) as sb:
        assert sb.load({"p": program()}) == {"p": None}
        assert sb.worker_pid == launch.proc.pid
        assert sb.run_frame(real_frame, [("p", QUERY)])[0].ok
    assert launch.proc.poll() is not None  # the sandbox stopped it
    unused = WorkerLaunch()
    folder = Path(unused.socket_dir)
    unused.close()
    assert unused.proc.poll() is not None and not folder.exists()
    given = WorkerLaunch()
    Sandbox(config=SandboxConfig(isolation="none"), launch=given).close()
    assert given.proc.poll() is not None


def test_a_worker_started_ahead_loads_torch_before_anyone_connects() -> None:
    """The worker's slow imports (torch, for CarNet's runtime, which the default backends load only when made)
    happen before it connects, so that they overlap what the parent does first (a mission's reset)."""
    import time
    from pathlib import Path

    from reasoner import WorkerLaunch

    launch = WorkerLaunch()
    try:
        maps = Path(f"/proc/{launch.proc.pid}/maps")
        deadline = time.monotonic() + 60
        while "libtorch" not in maps.read_text() and time.monotonic() < deadline and launch.proc.poll() is None:
            time.sleep(0.2)
        assert "libtorch" in maps.read_text()
    finally:
        launch.close()


def test_traced_runs_cross_the_wire_from_a_worker(real_frame):
    """With `trace` on, tool calls (frames, masks, points, crops) come back through the worker's allow-listed
    pickles, the same as in process; results at the limits stay an error in both isolations."""
    from reasoner.synthesizer import synthesize

    good = synthesize(parse_description("a red SUV"), tuple(TOOLS))
    over = Program("def find_eoi(frame, query):\n    return [Candidate(" + D + ", Point3D((0.0, 0.0, 0.0), "
                   "((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))) for i in range(101)]\n")
    seen = {}
    for isolation in ("process", "none"):
        with Sandbox(config=SandboxConfig(trace=True, isolation=isolation, time_budget_ms=10000)) as sb:
            assert sb.load({"good": good, "over": over}) == {"good": None, "over": None}
            res, bad = sb.run_frame(real_frame, [("good", QUERY), ("over", QUERY)])
        assert res.ok and res.candidates and {c.tool for c in res.calls} >= {"find", "segment", "project_to_3d"}
        assert bad.error is not None and bad.error.kind == "return_type" and "101 candidates" in bad.error.message
        seen[isolation] = [(c.detection, c.point.xyz.tolist(), dict(c.point.extras)) for c in res.candidates]
    assert seen["process"] == seen["none"]


def test_the_frame_buffer_leaves_nothing_behind_even_if_the_parent_is_killed(real_frame, tmp_path):
    """The buffer the worker reads frames from has no name (a memfd, inherited by the worker): a parent killed
    with SIGKILL, which runs no cleanup, leaves no /dev/shm file."""
    import os
    import subprocess
    import sys
    import time
    from pathlib import Path

    shm = Path("/dev/shm")
    before = set(shm.glob("neusis-frame-*")) if shm.is_dir() else set()
    ready = tmp_path / "ready"
    script = ("import time, pathlib\n"
              "from mission.generator import GeneratorRequest, generate_scenario\n"
              "from sim.simulator import BuiltinSimulator, SimConfig\n"
              "from reasoner import Sandbox, Program, EOIQuery\n"
              "from mission.descriptions import parse_description\n"
              "f = BuiltinSimulator(SimConfig()).reset(generate_scenario(GeneratorRequest(seed=50000)))\n"
              "sb = Sandbox()\n"
              "sb.load({'p': Program('def find_eoi(frame, query):\\n    return []\\n')})\n"
              "sb.run_frame(f, [('p', EOIQuery.from_description('e', parse_description('a red SUV')))])\n"
              f"pathlib.Path({str(ready)!r}).write_text(str(sb.worker_pid))\n"
              "time.sleep(600)\n")
    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.time() + 120
        while not ready.exists() and time.time() < deadline and proc.poll() is None:
            time.sleep(0.1)
        assert ready.exists(), "the sandbox did not start"
        held = [os.readlink(f"/proc/{proc.pid}/fd/{fd}") for fd in os.listdir(f"/proc/{proc.pid}/fd")]
        assert any("neusis-frame" in h for h in held), held
        assert not any(Path(h).exists() for h in held if "neusis-frame" in h)  # no name on any file system
    finally:
        proc.kill()
        proc.wait(10)
    after = set(shm.glob("neusis-frame-*")) if shm.is_dir() else set()
    assert after <= before


def test_a_frame_run_ahead_is_collected_or_undone_without_a_trace() -> None:
    """`run_ahead` starts a frame in the worker; `run_frame` on it reads those results, and `discard` undoes
    them, the tracker's step included: the same candidates and track ids as frames run one by one."""
    import math

    from mission import GeneratorRequest, generate_scenario, resolve_world
    from mission.frame import CameraPose
    from reasoner.synthesizer import synthesize
    from sim import BuiltinSimulator, SimConfig

    scenario = generate_scenario(GeneratorRequest(seed=50001))
    car = resolve_world(scenario).car(scenario.truth["eoi1"])
    sim = BuiltinSimulator(SimConfig(width=320, height=240))
    sim.reset(scenario)
    def view(dx: float, dy: float) -> Frame:
        return sim.render(CameraPose.from_angles(car.x - 20 + dx, car.y - 20 + dy, 30.0, math.pi / 4,
                                                 -math.radians(50)))

    frames = [view(8 * k, 8 * k) for k in range(3)] + [view(-150, 40)]  # the last: other cars, new track ids
    sim.close()
    good = synthesize(parse_description("a red SUV"), tuple(TOOLS))
    jobs = [("p", QUERY)]

    def seen(results) -> list:
        (r,) = results
        assert r.ok, r.error
        return [(c.detection.box, c.track_id) for c in r.candidates]

    with Sandbox(config=SandboxConfig(time_budget_ms=10000)) as sb:
        assert sb.load({"p": good}) == {"p": None}
        one_by_one = [seen(sb.run_frame(f, jobs)) for f in frames[:3]]
    assert 13 in {t for _, t in one_by_one[2]}  # a new track on the third frame: its id counts what came before

    with Sandbox(config=SandboxConfig(time_budget_ms=10000)) as sb:
        assert sb.load({"p": good}) == {"p": None}
        ahead = [seen(sb.run_frame(frames[0], jobs))]
        assert sb.run_ahead(frames[3], jobs)  # a frame the caller takes back
        sb.discard()
        assert sb.run_ahead(frames[1], jobs)
        assert sb.load({"q": program()}) == {"q": None}  # another request first undoes it: run again below
        ahead.append(seen(sb.run_frame(frames[1], jobs)))
        assert sb.run_ahead(frames[2], jobs)
        ahead.append(seen(sb.run_frame(frames[2], jobs)))
        assert sb.frames_ahead == (3, 2) and sb.restarts == 0
    assert ahead == one_by_one
    with Sandbox(config=SandboxConfig(isolation="none")) as sb:
        assert not sb.run_ahead(frames[0], jobs)  # nothing runs beside the caller in process


def test_a_backend_whose_state_cannot_be_saved_turns_running_ahead_off(real_frame) -> None:
    """The shipped backends can save their state (`Toolkit.rewindable`); a stateful one without `snapshot()`
    makes `run_ahead` decline, so nothing is run that could not be undone, and frames still run in turn."""
    from tools.toolkit import ToolConfig, Toolkit

    assert Toolkit().rewindable
    tools = ToolConfig(modules=["tests.stateful_plugin_tools"], backends={"track": "reset-only"})
    assert not Toolkit(tools).rewindable
    code = program("return [Candidate(t.detection, project_to_3d(frame, segment(frame, t.detection)), track_id=t.id) "
                   "for t in track(frame, find(frame, 'car'))]")
    with Sandbox(tools, config=SandboxConfig(time_budget_ms=10000)) as sb:
        assert sb.load({"p": code}) == {"p": None}
        assert not sb.run_ahead(real_frame, [("p", QUERY)]) and sb.frames_ahead == (0, 0)
        (res,) = sb.run_frame(real_frame, [("p", QUERY)])
        assert res.ok and res.candidates and res.candidates[0].track_id == 1


def test_a_frame_prefetched_reaches_the_tools_between_two_tool_calls_of_the_frame_before(real_frame) -> None:
    """`prefetch` hands the worker the next frame while it still runs this one: the worker takes it between two
    tool calls of the running program and lets the tools start on it (`Toolkit.prefetch`), and the frame then
    run as PREFETCHED is that frame. The detections are those of a sandbox without prefetching."""
    from dataclasses import replace

    from tools.toolkit import ToolConfig

    tools = ToolConfig(modules=["tests.prefetch_plugin_tools"], backends={"find": "prefetching"})
    code = program("slow = find(frame, 'slow car')",
                   "now = find(frame, 'car')",
                   "return [Candidate(d, project_to_3d(frame, d, 'bbox_center')) for d in slow + now]")
    frames = [real_frame, replace(real_frame, index=real_frame.index + 1)]
    jobs = [("p", QUERY)]

    def labels(results) -> list[tuple[str, tuple[float, ...]]]:
        (r,) = results
        assert r.ok, r.error
        return [(c.detection.label, c.detection.box) for c in r.candidates]

    with Sandbox(tools, config=SandboxConfig(time_budget_ms=10000)) as sb:
        assert not sb.prefetch(frames[0])  # no worker running yet: nothing to hand it to
        assert sb.load({"p": code}) == {"p": None}
        first = labels(sb.run_frame(frames[0], jobs))
        assert sb.run_ahead(frames[0], jobs)
        assert sb.prefetch(frames[1])  # sent while the worker runs frames[0]
        during = labels(sb.run_frame(frames[0], jobs))
        second = labels(sb.run_frame(frames[1], jobs))
        # one prefetch per slot may be unread; a third waits until a frame's answer shows the worker read them
        more = [replace(real_frame, index=real_frame.index + k) for k in (2, 3, 4)]
        assert sb.prefetch(more[0]) and sb.prefetch(more[1]) and not sb.prefetch(more[2])
        later = labels(sb.run_frame(more[1], jobs))
        assert sb.prefetch(more[2])
        assert sb.restarts == 0 and sb.frames_prefetched == 2  # frames[1] and more[1] ran from their prefetch
    n = len(first) // 2
    (before,) = {lab for lab, _ in first}  # "late/K": K frames prefetched so far (the worker's warm-up one)
    k = int(before.split("/")[1])
    assert n > 0 and before == f"late/{k}"
    # the slow call ran before the prefetch was taken, the next one after it: between the two tool calls
    assert {lab for lab, _ in during[:n]} == {f"late/{k}"} and {lab for lab, _ in during[n:]} == {f"late/{k + 1}"}
    assert {lab for lab, _ in second} == {f"early/{k + 1}"}  # the frame run is the one the tools had early
    assert {lab for lab, _ in later} == {f"early/{k + 3}"}

    with Sandbox(tools, config=SandboxConfig(time_budget_ms=10000, prefetch=False)) as sb:
        assert sb.load({"p": code}) == {"p": None}
        sb.run_frame(frames[0], jobs)
        assert not sb.prefetch(frames[1])
        plain = labels(sb.run_frame(frames[1], jobs))
    assert [box for _, box in plain] == [box for _, box in second]
