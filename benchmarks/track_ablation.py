"""Do GRiD's track ids change what the world model concludes? Recorded streams replayed with and without them.

    .venv/bin/python benchmarks/track_ablation.py 'DIR/*.pkl' [--radius 3] [--out FILE]
    .venv/bin/python benchmarks/track_ablation.py DIR --record CONFIG [--frames 300] [--out FILE]
    .venv/bin/python benchmarks/track_ablation.py 'DIR/*.pkl' --position-noise 0,1,2,3 [--track-gate 21.1] [--unmodelled] [--out FILE]
    .venv/bin/python benchmarks/track_ablation.py 'DIR/*.pkl' --pose-error 1.5,60,1 [--track-gate 21.1] [--out FILE]

With --record, DIR is a folder: the 12 flights of `benchmarks/calibration.py` are recorded into it through
CONFIG's GRiD (a preset or a file, e.g. `default-bbox`: CarNet with bbox-centre projection, where 3D
positions alone separate cars less well), each only when missing, and then replayed.

Each recorded stream (`neusis.worldmodel_eval.Stream`, e.g. from `benchmarks/calibration.py`) is replayed
through the default Bayesian world model twice: as recorded, and with every observation's track id
removed (association by the 3D gate alone). For each: the world objects with at least 2 observations
per true car they lie within --radius m of (fragmentation of the model's objects), all objects, and the
correct offline and online reports. Same observations, same points: only the track ids differ.

With --position-noise S1,S2,..., each stream is replayed at each level: every observation's ground
position is moved by independent Gaussian noise of that sd (m, per axis; its depth samples move with it)
and its covariance grows by the same variance, so the model knows how noisy the positions are. This
finds how bad 3D positions must be before the track ids change what the model concludes; the same
noise (seeded per stream and level) is used with and without track ids. With --unmodelled the covariances
stay as recorded, so the model believes its positions better than they are. Each --track-gate CHI2 adds a
replay with track ids whose same-track association uses that looser gate (the tracker's id as evidence
that the observation is its object's, beyond the nearest-object gate).

With --pose-error BIAS_SD_M,TAU_S,HEADING_SD_DEG the error is instead the kind a UAV's navigation gives: every
frame's camera pose off by a horizontal bias and a heading bias that drift slowly (`with_pose_error`), common to
all of a frame's observations and not told to the model.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import math
import sys
import zlib
from collections import Counter
from pathlib import Path

import numpy as np

from calibration import FLIGHTS
from grid.observations import Observation
from mission.frame import Pose
from mission.scoring import score_reports
from mission.world import resolve_world
from neusis.provenance import write_result
from neusis.run_config import load_config
from neusis.worldmodel_eval import Stream, record, replay
from sim import NavigationErrorConfig, NavigationTrack
from worldmodel import WorldModelConfig


def without_track_ids(stream: Stream) -> Stream:
    """The same stream with every observation's track id removed."""
    frames = [dataclasses.replace(fo, observations=tuple(dataclasses.replace(o, track_id=None)
                                                         for o in fo.observations)) for fo in stream.frames]
    return dataclasses.replace(stream, frames=frames)


def with_position_noise(stream: Stream, sd_m: float, seed: int, modelled: bool = True) -> Stream:
    """The same stream with every observation's ground position moved by N(0, sd_m^2) per axis, its depth
    samples moved with it and (when `modelled`) its covariance grown by sd_m^2 (independent per observation)."""
    if sd_m <= 0:
        return stream
    rng = np.random.default_rng(seed)
    var = np.diag([sd_m ** 2, sd_m ** 2, 0.0]) if modelled else np.zeros((3, 3))

    def moved(o):  # type: ignore[no-untyped-def]
        d = np.array([*rng.normal(0.0, sd_m, 2), 0.0])
        p = o.point
        samples = None if p.samples is None else (p.samples + d.astype(np.float32))
        return dataclasses.replace(o, point=dataclasses.replace(p, xyz=p.xyz + d, cov=p.cov + var, samples=samples))

    frames = [dataclasses.replace(fo, observations=tuple(moved(o) for o in fo.observations)) for fo in stream.frames]
    return dataclasses.replace(stream, frames=frames)


def with_pose_error(stream: Stream, error: NavigationErrorConfig, seed: int) -> Stream:
    """The same stream as if every frame's camera pose were off by a navigation error the model is not told about
    (`sim.navigation`: a horizontal and a heading bias, first-order Gauss-Markov), common to every observation of a
    frame: each observation's ground position (and its depth samples) rotates about the camera by the heading
    error, then shifts by the horizontal one. The images, and so the tracker's ids, are as recorded (at 1.5 m and
    60 s the bias moves about 0.2 m per axis between frames 0.5 s apart)."""
    if not stream.frames:
        return stream
    track = NavigationTrack(error, seed, stream.frames[-1].t)
    frames = []
    for fo in stream.frames:
        dx, dy, h = track.at(fo.t)
        x, y, z = (float(v) for v in fo.camera.position)
        true, believed = Pose(x, y, z, 0.0), Pose(x + dx, y + dy, z, h)  # about the camera

        def moved(o: Observation) -> Observation:
            p = o.point
            xyz = true.carry(believed, p.xyz[None])[0]
            samples = None if p.samples is None else true.carry(believed, p.samples).astype(np.float32)
            return dataclasses.replace(o, point=dataclasses.replace(p, xyz=xyz, samples=samples))

        frames.append(dataclasses.replace(fo, observations=tuple(moved(o) for o in fo.observations)))
    return dataclasses.replace(stream, frames=frames)


def figures(stream: Stream, radius_m: float, config: WorldModelConfig | None = None) -> Counter[str]:
    """Objects per true car, objects, correct offline and online reports of one replay (default world model
    unless `config`)."""
    world = resolve_world(stream.scenario)
    wm, online, offline = replay(stream, config or WorldModelConfig())
    per_car: Counter[int] = Counter()
    for o in wm.objects.values():
        if o.n < 2:
            continue
        i = min(range(len(world.cars)), key=lambda k: math.dist(o.position, world.cars[k].centre))
        if math.dist(o.position, world.cars[i].centre) <= radius_m:
            per_car[i] += 1
    off = score_reports(stream.scenario, [r.to_eoi_report() for r in offline])
    on = score_reports(stream.scenario, [r.to_eoi_report() for r in online])
    return Counter({"cars": len(per_car), "car_objects": sum(per_car.values()), "objects": len(wm.objects),
                    "eois": off.n_eois, "offline_correct": off.n_correct_reports, "offline_reports": off.n_reports,
                    "online_found": sum(on.found.values()), "online_reports": on.n_reports,
                    "online_correct": on.n_correct_reports})


def record_flights(folder: Path, config_name: str, frames: int) -> None:
    """The calibration flights through `config_name`'s GRiD, saved in `folder` (those already there are kept)."""
    config = load_config(config_name)
    folder.mkdir(parents=True, exist_ok=True)
    for seed, weather, tod in FLIGHTS:
        path = folder / f"{config.name}-{seed}-{weather}-{tod}-{frames}f.pkl"  # named by the configuration
        if not path.is_file():
            record(seed, weather, tod, frames, config=config, log=sys.stderr).save(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("streams", help="a glob of recorded stream files (with --record: a folder)")
    ap.add_argument("--radius", type=float, default=3.0)
    ap.add_argument("--record", metavar="CONFIG", help="record the calibration flights through this configuration "
                                                       "into the folder STREAMS first (those missing)")
    ap.add_argument("--frames", type=int, default=300, help="with --record: frames per flight (default 300)")
    ap.add_argument("--position-noise", default="0", metavar="S1,S2,...",
                    help="replay at each of these ground-position noise levels (sd in m; default 0: as recorded)")
    ap.add_argument("--track-gate", type=float, action="append", default=[], metavar="CHI2",
                    help="also replay with track ids and this gate for an observation whose track id already has an "
                         "object (WorldModelConfig.track_gate_chi2, d^2 with 3 dof; repeatable)")
    ap.add_argument("--unmodelled", action="store_true",
                    help="leave each observation's covariance as recorded: the noise is an error the model does not "
                         "know about (as a mask that leaks onto the ground, or a pose error)")
    ap.add_argument("--pose-error", default=None, metavar="BIAS_SD_M,TAU_S,HEADING_SD_DEG",
                    help="replay with a navigation error the model is not told about (`with_pose_error`) instead of "
                         "--position-noise")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    try:
        levels = [float(v) for v in args.position_noise.split(",")]
    except ValueError:
        ap.error(f"--position-noise: comma-separated numbers of metres, got {args.position_noise!r}")
    if any(not (math.isfinite(v) and v >= 0) for v in levels):
        ap.error(f"--position-noise: each level must be a finite number >= 0, got {args.position_noise!r}")
    if any(not (math.isfinite(g) and g > 0) for g in args.track_gate):
        ap.error(f"--track-gate: each gate must be a finite number > 0, got {args.track_gate}")
    pose_error: NavigationErrorConfig | None = None
    if args.pose_error:
        try:
            bias, tau, heading = (float(v) for v in args.pose_error.split(","))
            pose_error = NavigationErrorConfig(position_sd_m=bias, correlation_s=tau, heading_sd_deg=heading)
        except ValueError as exc:  # pydantic's ValidationError is a ValueError
            ap.error(f"--pose-error: three numbers (bias sd m, tau s > 0, heading sd deg), got {args.pose_error!r}: "
                     f"{exc}")
        if levels != [0.0]:
            ap.error("--pose-error replaces --position-noise: give one or the other")
    if args.record:
        record_flights(Path(args.streams), args.record, args.frames)
        args.streams = str(Path(args.streams) / f"{load_config(args.record).name}-*-{args.frames}f.pkl")
    paths = sorted(glob.glob(args.streams))
    if not paths:
        raise SystemExit(f"track_ablation: no files match {args.streams!r}")
    rows: list[tuple[str, str, Counter[str]]] = []
    pooled: dict[str, Counter[str]] = {}
    for p in paths:
        recorded = Stream.load(Path(p))
        for sd in levels:
            if pose_error is not None:
                s = with_pose_error(recorded, pose_error, zlib.crc32(f"{Path(p).name}/{args.pose_error}".encode()))
            else:
                s = with_position_noise(recorded, sd, zlib.crc32(f"{Path(p).name}/{sd}".encode()),
                                        not args.unmodelled)
            variants = [("track ids", s, None), ("no track ids", without_track_ids(s), None),
                        *((f"track ids, track gate {g:g}", s, WorldModelConfig(track_gate_chi2=g))
                          for g in args.track_gate)]
            for name, stream, config in variants:
                variant = name if len(levels) == 1 and sd == 0 else f"{name}, noise {sd:g} m"
                f = figures(stream, args.radius, config)
                pooled[variant] = pooled.get(variant, Counter()) + f
                rows.append((Path(p).name, variant, f))

    def line(label: str, variant: str, f: Counter[str]) -> str:
        frag = f["car_objects"] / f["cars"] if f["cars"] else float("nan")
        f1 = 2 * f["offline_correct"] / (f["offline_reports"] + f["eois"]) if f["eois"] else float("nan")
        return (f"| {label} | {variant} | {frag:.3f} ({f['car_objects']}/{f['cars']}) | {f['objects']} | "
                f"{f['offline_correct']}/{f['offline_reports']} | {100 * f1:.1f} | {f['online_found']}/{f['eois']} | "
                f"{f['online_correct']}/{f['online_reports']} |")

    head = ["| stream | variant | objects per true car | objects | offline correct/reports | offline F1 (pooled) "
            "| EOIs found online | online correct/reports |", "|---|---|---|---|---|---|---|---|"]
    error = "" if pose_error is None else (
        f" with a pose error the model is not told about (bias sd {pose_error.position_sd_m:g} m, heading sd "
        f"{pose_error.heading_sd_deg:g} deg, correlation time {pose_error.correlation_s:g} s)")
    text = "\n".join([f"{len(paths)} streams ({args.streams}){error}, objects with >= 2 observations within "
                      f"{args.radius:g} m of a true car:", "", *head,
                      *(line("all", n, f) for n, f in pooled.items()), "", *head,
                      *(line(a, b, f) for a, b, f in rows)])
    print(text)
    if args.out:
        write_result(args.out, text, "Track ids in the world model: replay with and without them")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
