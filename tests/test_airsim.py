"""The AirSim adapter (sim.airsim) against a loopback msgpack-rpc server backed by the built-in simulator."""

from __future__ import annotations

import json
import math
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("cosysairsim", reason="the AirSim adapter's tests need the cosysairsim client "
                                          "(pip install 'neusis[airsim]')")

from mission import GeneratorRequest, generate_scenario  # noqa: E402
from mission.frame import Pose  # noqa: E402
from mission.maps import PriorMaps  # noqa: E402
from neusis.loop import LoopObserver, Tick  # noqa: E402
from neusis.observers.metrics import MACHINE_KEYS  # noqa: E402
from neusis.run_config import PRESETS, RunConfig  # noqa: E402
from neusis.runner import MissionRunner  # noqa: E402
from sim import BuiltinSimulator, EnvironmentSettings, FlyPath, SimConfig, environments  # noqa: E402
from sim.airsim import AirSimEnvironment, AirSimError, AirSimSettings  # noqa: E402
from sim.airsim.frames import (Quaternion, enu_to_ned, enu_yaw_to_ned, euler_to_quaternion, ned_to_enu,  # noqa: E402
                               ned_yaw_to_enu, quaternion_to_euler, wrap_angle)

from tests.airsim_server import LoopbackAirSim, LoopbackServer  # noqa: E402

W, H = 160, 120  # small frames: the adapter's checks do not depend on the size


@pytest.fixture(scope="module")
def scenario():
    s = generate_scenario(GeneratorRequest(seed=50002))
    return s.model_copy(update={"mission": s.mission.model_copy(update={"time_limit_s": 20.0})})


def _adapter(server: LoopbackServer, width: int = W, height: int = H, ground_truth: bool = False,
             **airsim: object) -> AirSimEnvironment:
    opts = {"vehicle": "Drone1", "timeout_s": 2.0, **airsim}
    return AirSimEnvironment(EnvironmentSettings(width, height, ground_truth),
                             AirSimSettings(port=server.port, **opts))


def _near(a: Pose, b: Pose, tol_m: float) -> bool:
    """Positions within tol_m metres (each axis), yaws within 1e-9 rad."""
    return (max(abs(a.x - b.x), abs(a.y - b.y), abs(a.z - b.z)) <= tol_m
            and abs(wrap_angle(a.yaw - b.yaw)) < 1e-9)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- NED <-> ENU -------------------------------------------------------------------------------
coord = st.floats(-1e4, 1e4, allow_nan=False)
angle = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=300)
@given(coord, coord, coord, angle)
def test_ned_enu_round_trip(x: float, y: float, z: float, yaw: float) -> None:
    n, e, d = enu_to_ned(x, y, z)
    assert (n, e, d) == (y, x, -z) and ned_to_enu(n, e, d) == (x, y, z)  # exact: a swap and a sign
    assert abs(wrap_angle(ned_yaw_to_enu(enu_yaw_to_ned(yaw)) - yaw)) < 1e-12
    q = euler_to_quaternion(0.0, 0.0, enu_yaw_to_ned(yaw))
    _, _, back = quaternion_to_euler(q)
    assert abs(wrap_angle(ned_yaw_to_enu(back) - yaw)) < 1e-9


@settings(max_examples=200)
@given(st.floats(-1.5, 1.5), st.floats(-3.0, 3.0), st.floats(-3.1, 3.1))
def test_quaternion_euler_round_trip(pitch: float, roll: float, yaw: float) -> None:
    p, r, y = quaternion_to_euler(euler_to_quaternion(pitch, roll, yaw))
    assert abs(p - pitch) < 1e-7 and abs(wrap_angle(r - roll)) < 1e-7 and abs(wrap_angle(y - yaw)) < 1e-7


def test_ned_axes() -> None:
    """East is NED yaw 90 degrees, north is 0; ENU up is NED down."""
    assert enu_yaw_to_ned(0.0) == pytest.approx(math.pi / 2) and enu_yaw_to_ned(math.pi / 2) == pytest.approx(0.0)
    assert enu_to_ned(1.0, 2.0, 30.0) == (2.0, 1.0, -30.0)
    assert quaternion_to_euler(Quaternion(1.0, 0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)


# -- frames and steps equal the built-in simulator's --------------------------------------------
def test_frames_equal_builtin(scenario) -> None:
    """RGB and segmentation exactly (uncompressed), depth exactly (float32 sent as float32 values), intrinsics and
    poses equal, for the first frame and after flying a while."""
    config = SimConfig(width=W, height=H, segmentation=True)
    ref = BuiltinSimulator(config)
    with LoopbackServer(LoopbackAirSim(scenario, config)) as server:
        env = _adapter(server, ground_truth=True)
        try:
            frames = [(env.reset(scenario), ref.reset(scenario))]
            assert env.camera == ref.camera
            s = scenario.mission.start
            path = FlyPath(((s.x + 40.0, s.y + 30.0, s.z), (s.x + 40.0, s.y - 30.0, s.z + 5.0)), 8.0)
            env.command(path)
            ref.command(path)
            for _ in range(5):
                a, b = env.step(0.5), ref.step(0.5)
                assert a.t == b.t and _near(a.pose, b.pose, 1e-9) and a.idle == b.idle
                frames.append((env.frame(), ref.frame()))
        finally:
            env.close()
            ref.close()
    for a, b in frames:
        assert a.index == b.index and a.t == b.t and a.intrinsics == b.intrinsics
        assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth) and np.array_equal(a.seg, b.seg)
        assert np.isinf(a.depth).any() == np.isinf(b.depth).any()
        assert _near(a.pose, b.pose, 1e-9)
        assert np.allclose(a.camera.position, b.camera.position, atol=1e-9)
        assert np.allclose(a.camera.rotation, b.camera.rotation, atol=1e-9)


def test_koz_events_equal_builtin(scenario) -> None:
    """A path straight across a KOZ: the same entries and exits, at the same times and places, through AirSim."""
    config = SimConfig(width=W, height=H)
    koz = scenario.mission.kozs[0]
    cx, cy = np.mean(np.array(koz.polygon)[:, :2], axis=0)
    s = scenario.mission.start
    path = FlyPath(((float(cx), float(cy), s.z), (2 * float(cx) - s.x, 2 * float(cy) - s.y, s.z)), 15.0)
    ref = BuiltinSimulator(config)
    with LoopbackServer(LoopbackAirSim(scenario, config)) as server:
        env = _adapter(server)
        try:
            env.reset(scenario)
            ref.reset(scenario)
            env.command(path)
            ref.command(path)
            got, want = [], []
            for _ in range(int(2 * math.dist((s.x, s.y), (cx, cy)) / 15.0 / 0.5) + 10):
                a, b = env.step(0.5), ref.step(0.5)
                got += a.koz_events
                want += b.koz_events
                assert a.t == b.t and a.idle == b.idle and a.collisions == b.collisions
        finally:
            env.close()
            ref.close()
    assert [(e.koz_id, e.entered) for e in want].count((koz.id, True)) >= 1
    assert [(e.koz_id, e.t, e.entered) for e in got] == [(e.koz_id, e.t, e.entered) for e in want]
    for a, b in zip(got, want):
        assert abs(a.x - b.x) < 1e-9 and abs(a.y - b.y) < 1e-9


def test_registered() -> None:
    assert "airsim" in environments().names
    assert RunConfig(environment="airsim").environment == "airsim"


def test_a_configuration_file_points_the_run_at_a_server(scenario, tmp_path: Path) -> None:
    from neusis.agent import make_environment
    from neusis.run_config import load_config

    with LoopbackServer(LoopbackAirSim(scenario, SimConfig(width=W, height=H))) as server:
        (tmp_path / "air.toml").write_text(f'preset = "neusis"\nenvironment = "airsim"\nwidth = {W}\nheight = {H}\n'
                                           f'[environment_options]\nport = {server.port}\nvehicle = "Drone1"\n'
                                           'timeout_s = 2.0\n')
        env = make_environment(load_config(str(tmp_path / "air.toml")))
        try:
            assert isinstance(env, AirSimEnvironment) and env.airsim.port == server.port
            assert env.airsim.vehicle == "Drone1" and env.camera.intrinsics.width == W
        finally:
            env.close()
    (tmp_path / "typo.toml").write_text('preset = "neusis"\nenvironment = "airsim"\n[environment_options]\nhots = "x"\n')
    with pytest.raises(ValueError, match="hots"):
        make_environment(load_config(str(tmp_path / "typo.toml")))


def test_prior_maps_from_voxel_grid(scenario) -> None:
    """simCreateVoxelGrid's binvox file, read back as the ENU occupancy grid: the built-in world's, voxel for voxel;
    the BEV map is all grass (unknown), with a warning."""
    backend = LoopbackAirSim(scenario, SimConfig(width=W, height=H))
    with LoopbackServer(backend) as server:
        env = _adapter(server)
        try:
            env.reset(scenario)
            with pytest.warns(UserWarning, match="no BEV class map of the Unreal world"):
                maps = env.prior_maps()
            assert env.prior_maps() is maps  # asked once per reset
        finally:
            env.close()
        truth = backend.sim.prior_maps().occupancy
    assert maps.occupancy.grid == truth.grid and (maps.occupancy.z0, maps.occupancy.dz) == (truth.z0, truth.dz)
    assert truth.occupied.any() and np.array_equal(maps.occupancy.occupied, truth.occupied)
    assert maps.bev.grid == truth.grid and not maps.bev.classes.any()


def test_prior_maps_without_voxel_grid(scenario) -> None:
    """A server without simCreateVoxelGrid: an empty occupancy grid over the world, and a warning that says so."""
    backend = LoopbackAirSim(scenario, SimConfig(width=W, height=H))
    backend.voxels = False
    with LoopbackServer(backend) as server:
        env = _adapter(server)
        try:
            env.reset(scenario)
            with pytest.warns(UserWarning, match=r"no voxel grid \(.*simCreateVoxelGrid is not implemented.*\); "
                                                 r"planning goes around KOZs only") as record:
                maps = env.prior_maps()
        finally:
            env.close()
    print(record[0].message)
    half = scenario.world.size_m / 2
    assert maps.occupancy.grid.extent == (-half, half, -half, half)
    assert not maps.occupancy.occupied.any() and not maps.bev.classes.any()


# -- a whole mission -------------------------------------------------------------------------------
class _Trajectory(LoopObserver):
    """Every tick's full-precision step and frame pose."""

    def __init__(self) -> None:
        self.ticks: list[tuple] = []

    def on_tick(self, tick: Tick) -> None:
        s = tick.step
        self.ticks.append((s.t, s.pose, s.koz_events, s.collisions, s.idle, tick.frame.index,
                           int(tick.frame.rgb.astype(np.int64).sum())))


def _timeless(events: list[dict]) -> list[dict]:
    """Events without their wall-clock fields (milliseconds of work)."""
    return [{k: v for k, v in e.items() if not k.endswith("_ms")} for e in events]


def _first_difference(a: list[dict], b: list[dict]) -> str:
    """The first event where two event logs part (or where the shorter one ends), for a failure message."""
    for i, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return f"event {i}: {x} against {y}"
    return "none" if len(a) == len(b) else f"one log ends at event {min(len(a), len(b))}"


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:AirSim")
def test_mission_equals_builtin(scenario, tmp_path: Path) -> None:
    """The `neusis` preset through AirSim and on the built-in simulator directly (given the adapter's prior maps:
    the built-in occupancy, by way of the voxel grid, and an all-grass BEV map): the same trajectory (positions
    within 1e-6 m, yaw within 1e-9 rad; so far exactly equal), frames, events, reports and metrics (wall-clock
    fields aside)."""
    config = PRESETS["neusis"]
    sim_config = SimConfig(width=config.width, height=config.height)
    with LoopbackServer(LoopbackAirSim(scenario, sim_config)) as server:
        env = _adapter(server, config.width, config.height, timeout_s=5.0)
        via = _Trajectory()
        try:
            m_airsim = MissionRunner(scenario, config, tmp_path / "airsim", cache_dir=str(tmp_path / "cache-a"), env=env,
                                     extra_observers=[via]).run()
            maps = env.prior_maps()
        finally:
            env.close()

    class Direct(BuiltinSimulator):
        def prior_maps(self) -> PriorMaps:
            return maps

    ref = Direct(sim_config)
    direct = _Trajectory()
    try:
        m_builtin = MissionRunner(scenario, config, tmp_path / "builtin", cache_dir=str(tmp_path / "cache-b"), env=ref,
                                  extra_observers=[direct]).run()  # each its own new cache: both synthesize
    finally:
        ref.close()
    assert m_airsim["status"] == m_builtin["status"] == "time_limit" and m_airsim["frames"] == 40
    assert len(via.ticks) == len(direct.ticks) == 40
    events = [_timeless([json.loads(line) for line in (tmp_path / d / "events.jsonl").read_text().splitlines()])
              for d in ("airsim", "builtin")]
    parted = _first_difference(*events)  # a plan, program error or report before the tick names the cause
    fields = ("t", "pose", "KOZ events", "collisions", "idle", "frame index", "pixel sum")
    for i, (a, b) in enumerate(zip(via.ticks, direct.ticks)):
        differ = {f: (x, y) for f, x, y in zip(fields, a, b) if f != "pose" and x != y}
        assert not differ, f"tick {i}: AirSim against built-in {differ}; first differing {parted}"
        assert _near(a[1], b[1], 1e-6), f"tick {i}: pose {a[1]} against {b[1]}; first differing {parted}"
    assert {k: v for k, v in m_airsim.items() if k not in MACHINE_KEYS} == \
        {k: v for k, v in m_builtin.items() if k not in MACHINE_KEYS}
    assert events[0] == events[1], parted
    assert (tmp_path / "airsim" / "report.json").read_text() == (tmp_path / "builtin" / "report.json").read_text()


@pytest.mark.filterwarnings("ignore:AirSim")
def test_a_scenario_whose_world_is_in_airsim_flies_there(scenario, tmp_path: Path) -> None:
    """`world.backend` names the environment; the configuration's environment_options go over its options."""
    from mission.schema import WorldBackend
    from neusis.agent import make_environment

    config = PRESETS["neusis"].model_copy(update={"width": W, "height": H})
    with LoopbackServer(LoopbackAirSim(scenario, SimConfig(width=W, height=H))) as server:
        backend = WorldBackend(name="airsim", options={"port": server.port, "vehicle": "Drone1", "timeout_s": 2.0})
        there = scenario.model_copy(update={
            "world": scenario.world.model_copy(update={"backend": backend}),
            "mission": scenario.mission.model_copy(update={"time_limit_s": 2.0})})
        metrics = MissionRunner(there, config, tmp_path / "run", cache_dir=str(tmp_path / "cache")).run()
        assert metrics["status"] == "time_limit" and metrics["frames"] == 4
    elsewhere = config.model_copy(update={"environment_options": {"port": _free_port(), "timeout_s": 1.0}})
    metrics = MissionRunner(there, elsewhere, tmp_path / "gone", cache_dir=str(tmp_path / "cache")).run()
    assert metrics["status"] == "error" and "cannot reach the AirSim server" in metrics["error"]
    with pytest.raises(ValueError, match="the scenario's world is in 'airsim'"):
        make_environment(config.model_copy(update={"environment": "replay-of-mine"}), there)


# -- errors ------------------------------------------------------------------------------------------
def test_server_not_reachable() -> None:
    port = _free_port()
    t0 = time.monotonic()
    with pytest.raises(AirSimError, match=rf"cannot reach the AirSim server at 127\.0\.0\.1:{port}.*start the Unreal "
                                          r"environment with the AirSim plugin, or check host/port") as err:
        AirSimEnvironment(EnvironmentSettings(), AirSimSettings(port=port, timeout_s=1.0))
    assert time.monotonic() - t0 < 10
    print(err.value)


@pytest.mark.parametrize("wrong, pattern", [
    ({"vehicle": "Drone7"}, r"vehicle 'Drone7' is not on the AirSim server at .*settings\.json "
                            r"'Vehicles'.*Vehicle API for 'Drone7' is not available"),
    ({"camera": "front"}, r"camera 'front' of vehicle 'Drone1' is not on the AirSim server.*"
                          r"'Cameras'.*Camera 'front' does not exist"),
], ids=["vehicle", "camera"])
def test_wrong_vehicle_or_camera(scenario, wrong: dict[str, str], pattern: str) -> None:
    with LoopbackServer(LoopbackAirSim(scenario, SimConfig(width=W, height=H))) as server:
        with pytest.raises(AirSimError, match=pattern) as err:
            _adapter(server, **wrong)
    print(err.value)


def test_wrong_camera_in_images(scenario) -> None:
    """A server that knows the camera's info but sends it no image (an empty response) names the camera too."""
    backend = LoopbackAirSim(scenario, SimConfig(width=W, height=H))
    with LoopbackServer(backend) as server:
        env = _adapter(server)
        try:
            backend.camera = "1"  # from now on the server has no camera "0": empty image responses
            with pytest.raises(AirSimError, match=r"camera '0' of vehicle 'Drone1' is not on the AirSim server.*"
                                                  r"empty images") as err:
                env.frame()
        finally:
            env.close()
    print(err.value)


def test_image_size_mismatch(scenario) -> None:
    with LoopbackServer(LoopbackAirSim(scenario, SimConfig(width=W, height=H))) as server:
        env = _adapter(server, width=2 * W, height=2 * H)
        try:
            with pytest.raises(AirSimError, match=rf"camera '0' of vehicle 'Drone1' gives {W}x{H} Scene images, "
                                                  rf"the mission asks for {2 * W}x{2 * H}: .*CaptureSettings") as err:
                env.reset(scenario)
        finally:
            env.close()
    print(err.value)


@pytest.mark.filterwarnings("ignore:AirSim")
def test_server_stops_answering_mid_mission(scenario, tmp_path: Path) -> None:
    """The server hangs after a few steps: the call times out, the run ends with status error and the reason."""
    config = PRESETS["neusis"].model_copy(update={"width": W, "height": H})
    backend = LoopbackAirSim(scenario, SimConfig(width=W, height=H))
    backend.hang_after_steps = 35  # 10 sub-steps a tick: the fourth tick's step hangs
    with LoopbackServer(backend) as server:
        env = _adapter(server, timeout_s=2.0)
        try:
            t0 = time.monotonic()
            metrics = MissionRunner(scenario, config, tmp_path, cache_dir=str(tmp_path / "cache"), env=env).run()
            assert time.monotonic() - t0 < 60
            written = json.loads((tmp_path / "metrics.json").read_text())
            end = json.loads((tmp_path / "events.jsonl").read_text().splitlines()[-1])
            assert metrics["status"] == written["status"] == end["status"] == "error" and metrics["frames"] == 3
            assert end["error"] == written["error"]
            assert "AirSimError: the AirSim server at 127.0.0.1:" in end["error"]
            assert "did not answer simIsPaused within 2 s: the simulator stopped or hangs" in end["error"]
            print(end["error"])
        finally:
            t0 = time.monotonic()
            env.close()
            closing_s = time.monotonic() - t0
    assert closing_s < 0.5  # close() does not wait on a server that stopped answering
