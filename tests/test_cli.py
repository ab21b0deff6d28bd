"""The `neusis` command line end to end: generate, show, render, help and bad arguments."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest


def neusis(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "neusis", *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "scenario.json"
    r = neusis("scenario", "generate", "--seed", "50000", "--eois", "2", "--aois", "3", "--kozs", "1", "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert "2 EOIs" in r.stdout and "3 AOIs" in r.stdout and "1 KOZs" in r.stdout
    return out


def test_show_writes_a_png_and_lists_the_eois(scenario_file: Path, tmp_path: Path) -> None:
    png = tmp_path / "bev.png"
    r = neusis("scenario", "show", str(scenario_file), "-o", str(png))
    assert r.returncode == 0, r.stderr
    assert "eoi1" in r.stdout and "eoi2" in r.stdout and str(png) in r.stdout
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 500 and img.shape[1] > 500


def test_render_writes_every_image(scenario_file: Path, tmp_path: Path) -> None:
    r = neusis("render", "--scenario", str(scenario_file), "--pose=0,0,30,0.5,-0.9", "--out", str(tmp_path),
               "--width", "160", "--height", "120", "--weather", "fog")
    assert r.returncode == 0, r.stderr
    depth = np.load(tmp_path / "depth.npy")
    seg = np.load(tmp_path / "seg.npy")
    assert depth.shape == (120, 160) and depth.dtype == np.float32 and np.isfinite(depth).all()
    assert seg.shape == (120, 160) and seg.dtype == np.int32 and (seg > 0).all()
    for name in ("rgb.png", "depth.png", "seg.png"):
        img = cv2.imread(str(tmp_path / name))
        assert img is not None and img.shape == (120, 160, 3)
    meta = json.loads((tmp_path / "frame.json").read_text())
    assert meta["intrinsics"]["fx"] == pytest.approx(80.0)
    assert meta["objects"], "frame.json names the visible objects"


@pytest.mark.parametrize("args,phrase", [
    (["scenario", "generate", "--seed", "1", "--eois", "9", "-o", "x.json"], "--eois: 9 is outside [1, 4]"),
    (["scenario", "generate", "--seed", "1", "--aois", "1", "-o", "x.json"], "--aois: 1 is outside [2, 6]"),
    (["render", "--scenario", "missing.json", "--pose=0,0,30,0,-1", "--out", "o"], "cannot read"),
])
def test_bad_arguments_exit_2_with_one_line(args: list[str], phrase: str, tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "neusis", *args], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert phrase in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_bad_pose_is_a_usage_error(scenario_file: Path, tmp_path: Path) -> None:
    r = neusis("render", "--scenario", str(scenario_file), "--pose", "0,0", "--out", str(tmp_path))
    assert r.returncode == 2 and "x,y,z,yaw,pitch" in r.stderr


@pytest.mark.parametrize("sub", [[], ["scenario"], ["scenario", "generate"], ["scenario", "validate"],
                                 ["scenario", "show"], ["render"], ["train"], ["train", "perception"],
                                 ["train", "clip-probe"], ["train", "int8"]])
def test_every_command_has_help(sub: list[str]) -> None:
    r = neusis(*sub, "--help")
    assert r.returncode == 0 and "usage: neusis" in r.stdout


def test_commands_other_than_train_start_without_torch() -> None:
    """Parsing a command line other than `neusis train ...` and discovering the tool backends import no torch
    (2 s of start-up): a mission's main process never needs it, only the sandbox worker's CarNet does."""
    code = ("import sys\n"
            "from neusis.cli import build_parser\n"
            "from tools.registry import Registry\n"
            "for line in (['--version'], ['run', '--seed', '1', '--out', 'o'], ['perception', 'eval', '--help']):\n"
            "    try:\n"
            "        build_parser(line).parse_args(line)\n"
            "    except SystemExit:\n"
            "        pass\n"
            "assert Registry.discover().backend_names('find')\n"
            "print('torch' in sys.modules)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "False"


def test_train_commands_are_parsed_with_their_options() -> None:
    """`train`'s commands are built when the command line names `train` (and when no command line is given)."""
    from neusis.cli import build_parser

    line = ["train", "int8", "--frames-per-seed", "3"]
    assert build_parser(line).parse_args(line).frames_per_seed == 3
    assert build_parser().parse_args(line).frames_per_seed == 3


def test_reason_json_says_which_words_it_did_not_use(capsys) -> None:
    """`neusis reason --json` carries the words that gave no meaning; an unknown word is an error naming it."""
    from neusis.cli import main

    assert main(["reason", "a dark-coloured sedan", "--no-cache", "--no-trial", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["words_not_used"] == ["coloured"]
    assert info["formula"] == "type_sedan & (color_black | color_blue | color_green | color_red)"
    assert main(["reason", "the silver 4x4 parked outside", "--no-cache", "--no-trial", "--json"]) == 2
    err = capsys.readouterr().err
    assert "'parked'" in err and "'outside'" in err
