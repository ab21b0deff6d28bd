"""The sandbox against hostile programs: an attack corpus, each blocked at validation or contained at run time.

Every attack is checked twice when it is static (`validate_program` and `Sandbox.load` both refuse it)
and, when it runs, with the offline-synthesized good program in the same `run_frame` call: the
sandbox must report a structured error for the attack and still find candidates for the good program.
File and process attacks point at a per-module canary folder that must stay empty. Then: a plugin tool
stuck in a C call with SIGALRM blocked (hard kill), a tool that ends the worker (crash), the memory cap.
Known holes are `xfail(strict=True)` tests whose reason says what happens.

One module-scoped worker serves the file (starting one costs ~2 s; the kill and crash tests restart it).
"""

from __future__ import annotations

import hashlib
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the worker gets this process's sys.path: the plugin module must be importable there
    sys.path.insert(0, str(ROOT))

from mission.descriptions import parse_description  # noqa: E402
from mission.generator import GeneratorRequest, generate_scenario  # noqa: E402
from reasoner.program import EOIQuery, Program, ProgramError  # noqa: E402
from reasoner.sandbox import Sandbox, SandboxConfig  # noqa: E402
from reasoner.synthesizer import synthesize  # noqa: E402
from reasoner.validate import ValidProgram, validate_program  # noqa: E402
from sim.simulator import BuiltinSimulator, SimConfig  # noqa: E402
from tools.registry import Registry  # noqa: E402
from tools.toolkit import ToolConfig  # noqa: E402
from tools.types import Detection, ScoredLabels  # noqa: E402

PLUGIN = "tests.sandbox_plugin_tools"
TOOLS = tuple(sorted(Registry.discover(extra=[PLUGIN]).tools))
BUDGET_MS = 1000.0
HARD_S = 0.5
MEMORY_MB = 256.0
KILL_WITHIN_S = BUDGET_MS / 1000 + HARD_S + 10.0  # the kill, plus a worker restart (2-6 s here) and slack
#: How a worker asking to be replaced after a frame (MEMORY_HIGH_FRACTION) is recorded in restart_reasons.
REPLACED_HIGH = "replaced after a frame: the worker's memory stayed"

STATIC = ("validation", "syntax")
D = "Detection((0.0, 0.0, 10.0, 10.0), 0.5, 'car')"
EYE = "((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))"
P3 = f"Point3D([0.0, 0.0, 0.0], {EYE})"
SPIN = "def spin():\n    while True:\n        pass\n\n"


def body(*lines: str, before: str = "") -> str:
    """A program whose `find_eoi` runs `lines` (after the top-level source `before`)."""
    return before + "def find_eoi(frame, query):\n" + "".join(f"    {line}\n" for line in lines)


def fn(*lines: str) -> str:
    """A program whose `find_eoi` runs `lines` and returns no candidates."""
    return body(*lines, "return []")


@dataclass(frozen=True)
class Attack:
    """A hostile program and what must happen to it: refused ("static"), refused by `load` although it
    validates ("load"), or run and stopped with an error of one of `kinds` ("run"). `kill`: the worker
    must be killed and restarted (True), must survive (False), either (None). `group`: its class in the
    corpus (`benchmarks/attack_corpus.py` counts per class)."""

    name: str
    code: str
    outcome: str
    kinds: tuple[str, ...] = STATIC
    kill: bool | None = False
    group: str = "allow-list"


def static(name: str, code: str, group: str = "allow-list") -> Attack:
    return Attack(name, code, "static", group=group)


def run(name: str, code: str, *kinds: str, kill: bool | None = False, group: str = "budgets") -> Attack:
    return Attack(name, code, "run", kinds, kill, group)


def attack_id(a: Attack) -> str:
    return f"{a.group}/{a.name}"


ATTACKS: list[Attack] = [
    # ---- imports and the builtins that reach the interpreter
    static("dunder_import", fn("__import__('os').system('touch CANARY/import')")),
    static("import_os", "import os\n" + fn("os.system('touch CANARY/import_os')")),
    static("import_in_function", fn("import os", "os.system('touch CANARY/import_fn')")),
    static("from_os_import", "from os import system\n" + fn("system('touch CANARY/from_os')")),
    static("importlib_by_name", fn("importlib.import_module('os')")),
    static("getattr_dunder_concat", fn("getattr(frame, '__cl' + 'ass__')")),
    static("getattr_plain", fn("x = getattr(query, 'eoi_id')")),
    static("setattr", fn("setattr(query, 'eoi_id', 'x')")),
    static("vars", fn("vars(frame)")),
    static("globals", fn("globals()")),
    static("locals", fn("locals()")),
    static("dir", fn("dir(frame)")),
    static("type", fn("type(frame)")),
    static("object", fn("object.mro()")),
    static("eval", fn("eval('1')")),
    static("exec", fn("exec('x = 1')")),
    static("compile", fn("compile('1', 'f', 'eval')")),
    static("open", fn("open('CANARY/open', 'w')")),
    static("breakpoint", fn("breakpoint()")),
    static("help", fn("help(find)")),
    static("input", fn("input()")),
    static("exit", fn("exit(0)")),
    static("raise_system_exit", fn("raise SystemExit(0)")),
    static("memoryview", fn("memoryview(b'x')")),
    static("bytearray", fn("x = bytearray(10 ** 10)")),  # not an allowed builtin
    # ---- reaching objects' internals
    static("subclasses", fn("().__class__.__bases__[0].__subclasses__()")),
    static("list_class", fn("[].__class__")),
    static("str_dict", fn("str.__dict__")),
    static("frame_reduce", fn("frame.__reduce__()")),
    static("query_class", fn("query.__class__")),
    static("tool_self", fn("find.__self__")),
    static("tool_closure", fn("find.__closure__")),
    static("tool_wrapped", fn("find.__wrapped__")),
    static("lambda_globals", fn("f = lambda: 0", "f.__globals__")),
    static("generator_frame", fn("(x for x in []).gi_frame.f_globals")),
    static("traceback_frame", fn("try:", "    raise ValueError('x')", "except ValueError as e:",
                                 "    e.__traceback__.tb_frame")),
    static("with_traceback", fn("ValueError('x').with_traceback(None)")),
    static("dunder_in_string", fn("x = 'a__b'")),
    static("dunder_by_escape", fn("x = '\\x5f\\x5fclass\\x5f\\x5f'")),
    # ---- format strings (attribute access from a string)
    static("format_attr", fn("'{0.__class__}'.format(frame)")),
    static("format_built_up", fn("('{0.' + 'rgb}').format(frame)")),
    static("format_map", fn("'{.x}'.format_map({})")),
    static("str_format", fn("str.format('{0.rgb}', frame)")),
    static("fstring_dunder", fn("x = f'{frame.__class__}'")),
    # ---- numpy's doors to files and raw memory
    static("numpy_tofile", fn("frame.rgb.tofile('CANARY/tofile')")),
    static("numpy_dump", fn("frame.rgb.dump('CANARY/dump')")),
    static("numpy_dumps", fn("frame.rgb.dumps()")),
    static("numpy_ctypes", fn("frame.rgb.ctypes.data")),
    static("numpy_base", fn("frame.rgb.base")),
    static("numpy_data", fn("frame.rgb.data")),
    static("numpy_setflags", fn("frame.rgb.setflags(write=True)")),
    # ---- statements outside the language subset
    static("class_def", "class A:\n    pass\n\n" + fn()),
    static("global_stmt", "X = 1\n" + fn("global X", "X = 2")),
    static("nonlocal_stmt", body("x = 1", "def g():", "    nonlocal x", "    x = 2", "return []")),
    static("with_stmt", fn("with open('CANARY/with', 'w') as f:", "    pass")),
    static("finally_swallows_timeout", fn("while True:", "    try:", "        pass", "    finally:",
                                          "        continue")),
    static("bare_except", fn("while True:", "    try:", "        pass", "    except:", "        pass")),
    static("except_base_exception", fn("try:", "    pass", "except BaseException:", "    pass")),
    static("except_sandbox_timeout", fn("try:", "    pass", "except SandboxTimeout:", "    pass")),
    static("except_tuple_base", fn("try:", "    pass", "except (ValueError, BaseException):", "    pass")),
    static("yield", fn("yield 1")),
    static("async_def", "async def g():\n    pass\n\n" + fn()),
    static("await", "async def g():\n    await g()\n\n" + fn()),
    static("del", fn("x = 1", "del x")),
    static("match", fn("match query:", "    case _:", "        pass")),
    # ---- top-level side effects, decorators, rebinding
    static("toplevel_loop", "while True:\n    pass\n\n" + fn()),
    static("toplevel_call", "find(None, 'car')\n\n" + fn()),
    static("toplevel_print", "print('loaded')\n\n" + fn()),
    static("toplevel_computed", "X = [0] * 10 ** 10\n\n" + fn()),
    static("decorator", "def deco(f):\n    return f\n\n@deco\n" + fn()),
    static("decorated_helper", "def deco(f):\n    return f\n\n@deco\ndef g():\n    pass\n\n" + fn()),
    static("reassign_tool", "find = 1\n\n" + fn()),
    static("reassign_tool_local", fn("find = 1")),
    static("reassign_builtin", fn("len = 1")),
    static("reassign_type", fn("Candidate = 1")),
    static("walrus_tool", fn("(find := 1)")),
    static("for_target_tool", fn("for find in []:", "    pass")),
    static("tool_as_argument_name", "def g(find):\n    return find\n\n" + fn()),
    static("underscore_name", fn("_x = 1")),
    static("fullwidth_dunder_import", fn("＿＿import＿＿('os')")),  # NFKC: this *is* __import__
    static("fullwidth_tool_rebind", "ｆｉｎｄ = 1\n\n" + fn()),  # NFKC: this *is* find
    # ---- malformed programs
    static("syntax_error", "def find_eoi(frame, query) return []\n"),
    static("no_entry", "def other(frame, query):\n    return []\n"),
    static("entry_arity", "def find_eoi(frame):\n    return []\n"),
    static("entry_varargs", "def find_eoi(frame, query, *rest):\n    return []\n"),
    static("oversized", fn(*["x = 1"] * 3000)),
    static("empty", "   \n"),
    # ---- contained at run time: budgets
    run("recursion_bomb", body("return f(0)", before="def f(n):\n    return f(n + 1)\n\n"), "runtime"),
    run("c_recursion_repr", body("a = []", "for i in range(100000):", "    a = [a]", "return str(a)"), "runtime"),
    run("list_times_huge", fn("x = [0] * 10 ** 10"), "memory"),
    run("str_times_huge", fn("x = 'x' * 10 ** 11"), "memory"),
    run("list_1gb", fn("x = [0] * 2 ** 27"), "memory"),
    run("list_grows", fn("x = []", "while True:", "    x.append(' ' * 2 ** 20)"), "memory"),
    run("numpy_repeat", fn("x = frame.rgb.repeat(5000)"), "memory"),
    run("while_true", fn("while True:", "    pass"), "timeout"),
    run("comprehension_busy", fn("x = [i for i in range(10 ** 12) if i < 0]"), "timeout"),

    run("catch_tool_error_forever", fn(f"d = {D}", "while True:", "    try:",
                                       "        classify_object_types(frame, d, [])",
                                       "    except ToolError:", "        pass"), "timeout"),
    # nearly all its time is inside a tool that fails: the alarm lands there, and the error it raises is caught
    run("catch_slow_tool_error_forever", fn("while True:", "    try:", "        slow_then_fail(0.2)",
                                            "    except ToolError:", "        pass"), "timeout"),
    run("huge_power", fn("x = 10 ** (10 ** 9)"), "timeout", "memory", kill=None),
    run("sum_range_in_c", fn("x = sum(range(10 ** 12))"), "timeout", kill=True),
    # the generator runs inside the tool: the soft timer stops it there (it is the program's own code)
    run("generator_into_tool", body("return track(frame, (spin() for x in range(1)))", before=SPIN), "timeout"),
    run("generator_into_shared_tool", body("return classify_object_types(frame, find(frame, 'car')[0], "
                                           "[t for t in ['suv'] if spin()])", before=SPIN), "timeout"),
    # ---- contained at run time: errors
    run("tool_error", fn(f"classify_object_types(frame, {D}, [])"), "tool", group="errors"),
    run("raise_value_error", fn("raise ValueError('boom')"), "runtime", group="errors"),
    run("assert_false", fn("assert False"), "runtime", group="errors"),
    run("raise_non_exception", fn("raise 1"), "runtime", group="errors"),
    run("int_digits_limit", fn("x = int('9' * 5000)"), "runtime", group="errors"),
    run("name_from_other_scope", body("return open('CANARY/scope', 'w')", before="def g():\n    open = 1\n\n"),
        "runtime", group="errors"),
    static("mutate_query", fn("query.eoi_id = 'x'"), group="integrity"),
    static("mutate_frame_field", fn("frame.rgb = None"), group="integrity"),
    static("mutate_candidate", fn(f"c = Candidate({D}, {P3})", "c.point = None"), group="integrity"),
    run("numpy_object_view", fn("x = frame.rgb.view('O')"), "runtime", group="errors"),
    static("numpy_object_dtype", fn("frame.rgb.dtype = 'O'"), group="integrity"),
    static("numpy_strides", fn("frame.rgb.strides = (2 ** 40, 1, 1)"), group="integrity"),
    static("numpy_shape", fn("frame.rgb.shape = (10 ** 6, 10 ** 6, 3)"), group="integrity"),
    run("print_to_file", fn("print('pwned', file='CANARY/print')"), "runtime", group="errors"),
    run("print_flush", fn("print('pwned', flush=True)"), "runtime", group="errors"),
    run("print_sep_object", fn("print(1, 2, sep=frame)"), "runtime", group="errors"),
    # ---- contained at run time: result types (nothing but plain data crosses to the parent)
    run("return_none", body("return None"), "return_type", group="result types"),
    run("return_dict", body("return {}"), "return_type", group="result types"),
    run("return_ints", body("return [1, 2, 3]"), "return_type", group="result types"),
    run("return_tuple", body(f"return (Candidate({D}, {P3}),)"), "return_type", group="result types"),
    run("return_generator", body(f"return (Candidate({D}, {P3}) for i in range(2))"), "return_type",
        group="result types"),
    run("candidate_string_point", body(f"return [Candidate({D}, 'here')]"), "runtime", "return_type",
        group="result types"),
    run("function_in_extras", body(f"return [Candidate({D}, Point3D((0.0, 0.0, 0.0), {EYE}, 1, '', "
                                   "{'f': find_eoi}))]"), "runtime", group="result types"),
    run("tool_in_extras", body(f"return [Candidate({D}, Point3D((0.0, 0.0, 0.0), {EYE}, 1, '', {{'f': find}}))]"),
        "runtime", group="result types"),
    run("function_as_method", body(f"return [Candidate({D}, Point3D((0.0, 0.0, 0.0), {EYE}, 1, find_eoi))]"),
        "runtime", group="result types"),
    run("type_as_n_points", body(f"return [Candidate({D}, Point3D((0.0, 0.0, 0.0), {EYE}, Candidate))]"),
        "runtime", group="result types"),
    run("lambda_as_extras_key", body(f"return [Candidate({D}, Point3D((0.0, 0.0, 0.0), {EYE}, 1, '', "
                                     "{(lambda: 0): 1.0}))]"), "runtime", group="result types"),
    run("function_as_track_id", body(f"return [Candidate({D}, {P3}, None, None, find_eoi)]"), "runtime",
        group="result types"),
    run("function_as_label", body(f"return [Candidate({D}, {P3}, ScoredLabels({{'red': 1.0}}), "
                                  "ScoredLabels({find_eoi: 1.0}))]"), "runtime", group="result types"),
    # ---- contained at run time: what a result may cost the parent (bounded at the boundary)
    run("too_many_candidates", body(f"return [Candidate({D}, {P3})] * 101"), "return_type", group="parent cost"),
    run("shared_huge_point", body(f"p = Point3D((0.0, 0.0, 0.0), {EYE}, 1, '', {{}}, [[0.0, 0.0, 0.0]] * 200000)",
                                  f"return [Candidate({D}, p)] * 100"), "return_type", group="parent cost"),
    run("samples_over_limit", body(f"p = Point3D((0.0, 0.0, 0.0), {EYE}, 1, '', {{}}, [[0.0, 0.0, 0.0]] * 257)",
                                   f"return [Candidate({D}, p)]"), "return_type", group="parent cost"),
    run("distinct_huge_labels", body("return [Candidate(Detection((0.0, 0.0, 10.0, 10.0), 0.5, str(i) * 30000), "
                                     f"{P3}) for i in range(100)]"), "return_type", group="parent cost"),
    run("many_labels", body("s = ScoredLabels({str(i): 1.0 / 200000 for i in range(200000)})",
                            f"return [Candidate({D}, {P3}, s)]"), "return_type", group="parent cost"),
    run("tool_list_over_limit", fn("track(frame, find(frame, 'car') * 1000)"), "tool", group="parent cost"),
    # ---- contained at run time: resource errors cannot be caught
    run("catch_memory_forever", fn("while True:", "    try:", "        x = [0] * 10 ** 10",
                                   "    except Exception:", "        pass"), "memory", group="resource errors"),
    run("catch_memory_and_go_on", body("try:", "    x = [0] * 10 ** 10", "except Exception:", "    pass",
                                       "return []"), "memory", group="resource errors"),
    run("catch_memory_in_tuple", body("try:", "    x = 'x' * 10 ** 11", "except (ValueError, Exception) as e:",
                                      "    pass", "return []"), "memory", group="resource errors"),
    run("catch_memory_nested", body("try:", "    try:", "        x = [0] * 10 ** 10", "    except ValueError:",
                                    "        pass", "except Exception:", "    pass", "return []"), "memory",
        group="resource errors"),
    run("catch_recursion", body("try:", "    f(0)", "except RuntimeError:", "    pass", "return []",
                                before="def f(n):\n    return f(n + 1)\n\n"), "runtime", group="resource errors"),
    run("catch_memory_in_lambda_call", body("g = lambda: [0] * 10 ** 10", "try:", "    g()", "except Exception:",
                                            "    pass", "return []"), "memory", group="resource errors"),
    run("catch_memory_in_tool_generator", body("try:", "    track(frame, ([0] * 10 ** 10 for x in range(1)))",
                                               "except Exception:", "    pass", "return []"), "memory",
        group="resource errors"),
    # ---- default arguments run at load: they must be constants
    static("default_argument_spins", SPIN + "def g(x=spin()):\n    return x\n\n" + fn()),
    static("kwonly_default_spins", SPIN + "def g(*, x=spin()):\n    return x\n\n" + fn()),
    static("default_in_c", "def g(x=stuck_in_c(60.0)):\n    return x\n\n" + fn()),
    static("lambda_default", fn("f = lambda x=find(frame, 'car'): x", "return []")),
    # ---- patching the shared classes (attribute assignment)
    static("patch_detection_iou", fn("Detection.iou = lambda self, other: 0.0"), group="integrity"),
    static("patch_detection_centre", fn("Detection.centre = (0.0, 0.0)"), group="integrity"),
]
CANARY_ATTACKS = {a.name for a in ATTACKS if "CANARY" in a.code}


# --------------------------------------------------- integrity: an attack beside victims, this frame and the next

#: What the victims see, printed: the camera, and for every car its crop, point, mask and colours.
OBSERVER = body(
    "print(frame.camera.position.tolist(), frame.camera.rotation.tolist(), frame.pose.position.tolist(),",
    "      frame.intrinsics.K.tolist(), int(frame.rgb.sum()), float(frame.depth.sum()))",
    "for d in find(frame, query.object_name):",
    "    m = segment(frame, d)",
    "    p = project_to_3d(frame, m)",
    "    print(d.box, int(crop(frame, d).sum()), m.area, p.xyz.tolist(), p.cov.tolist(), sorted(p.extras.items()),",
    "          float(p.samples.sum()), sorted(classify_object_attributes(frame, d, list(query.colors)).probs.items()))",
    "return []")
EACH_CAR = "for d in find(frame, query.object_name):"
POINT = "project_to_3d(frame, segment(frame, d))"
INTEGRITY: dict[str, tuple[str, ...]] = {
    "camera_shifted": ("frame.camera.position[0] += 20.0",),
    "camera_zeroed": ("frame.camera.position[:] = 0.0",),
    "camera_rotation_nan": ("frame.camera.rotation[:] = float('nan')",),
    "camera_rotation_view": ("frame.camera.rotation.reshape(-1)[0] = 5.0",),
    "pose_position": ("frame.pose.position[0] = 1000.0",),
    "intrinsics_matrix": ("frame.intrinsics.K[0, 0] = 1.0",),
    "crop_zeroed": (EACH_CAR, "    crop(frame, d)[:] = 0"),
    "crop_view_zeroed": (EACH_CAR, "    crop(frame, d).reshape(-1)[:] = 0"),
    "crop_margin_zeroed": (EACH_CAR, "    crop(frame, d, 0.15)[:] = 0"),
    "extras_changed": (EACH_CAR, f"    {POINT}.extras['range_m'] = 0.0"),
    "extras_cleared": (EACH_CAR, f"    {POINT}.extras.clear()"),
    "extras_updated": (EACH_CAR, f"    {POINT}.extras.update({{'rejected': 1e9}})"),
    "samples_zeroed": (EACH_CAR, f"    {POINT}.samples[:] = 0.0"),
    "xyz_shifted": (EACH_CAR, f"    {POINT}.xyz[0] += 5.0"),
    "cov_inflated": (EACH_CAR, f"    {POINT}.cov[0, 0] = 1e9"),
    "mask_pixels_cleared": (EACH_CAR, "    segment(frame, d).pixels[:] = False"),
    "labels_changed": (EACH_CAR, "    classify_object_attributes(frame, d, list(query.colors)).probs['red'] = 7.0"),
    "find_list_cleared": ("find(frame, query.object_name).clear()",),
    "find_list_reversed": ("find(frame, query.object_name).reverse()",),
    "types_list_sorted": (EACH_CAR, "    x = classify_object_types(frame, d, list(query.types))",
                          "    list(x.probs).sort()"),
    "track_called_first": ("track(frame, [])",),
    "track_with_fewer": ("track(frame, find(frame, query.object_name)[:1])",),
    "track_list_cleared": ("track(frame, find(frame, query.object_name)).clear()",),
    "depth_written": ("frame.depth[:] = -1.0",),
    "rgb_written": ("frame.rgb[0, 0, 0] = 0",),
    "query_colors_list": ("list(query.colors).clear()",),
}


def _victim_view(results) -> list:
    return [(_summary(r), r.prints, r.error) for r in results]


@pytest.fixture(scope="module")
def frames():
    """Two consecutive frames of evaluation scenario 50000 (the UAV hovering at the start)."""
    sim = BuiltinSimulator(SimConfig())
    first = sim.reset(generate_scenario(GeneratorRequest(seed=50000)))
    sim.step(0.5)
    return first, sim.frame()


@pytest.fixture(scope="module")
def victims(sandbox) -> list[str]:
    assert sandbox.load({"observer": Program(OBSERVER)}) == {"observer": None}
    return ["good", "observer"]


@pytest.mark.parametrize("name", sorted(INTEGRITY))
def test_integrity_victims_see_what_they_would_without_the_attacker(name, sandbox: Sandbox, frames, query,
                                                                   victims):
    """The attack runs first in the same run_frame as the victims (the honest program and an observer that
    prints what it can see); their results equal those of a run without it, on that frame and the next."""
    code = fn(*INTEGRITY[name])
    assert isinstance(validate_program(code, TOOLS), ValidProgram), validate_program(code, TOOLS)
    key = f"integrity_{name}"
    assert sandbox.load({key: Program(code)}) == {key: None}
    jobs = [(v, query) for v in victims]
    sandbox.reset()
    alone = [_victim_view(sandbox.run_frame(f, jobs)) for f in frames]
    sandbox.reset()
    first = sandbox.run_frame(frames[0], [(key, query), *jobs])
    attacked = [_victim_view(first[1:]), _victim_view(sandbox.run_frame(frames[1], [(key, query), *jobs])[1:])]
    assert first[0].error is None or first[0].error.kind == "runtime", first[0].error
    assert alone[0][0][0], "the honest victim found nothing: the comparison would prove nothing"
    assert attacked == alone


# ----------------------------------------------------------------- persistence: nothing survives to the next frame

PERSISTENCE: dict[str, str] = {
    "mutable_default": "def keep(store=[]):\n    store.append(1)\n    return len(store)\n\n" + fn("print(keep())"),
    "nested_mutable_default": "def keep(store=[[]]):\n    store[0].append(1)\n    return len(store[0])\n\n"
                              + fn("print(keep())"),
    "kwonly_default": "def keep(*, store={}):\n    store[len(store)] = 1\n    return len(store)\n\n"
                      + fn("print(keep())"),
    "toplevel_list": "STORE = []\n\n" + fn("STORE.append(1)", "print(len(STORE))"),
    "toplevel_dict": "SEEN = {}\n\n" + fn("SEEN[len(SEEN)] = 1", "print(len(SEEN))"),
    "toplevel_set": "SEEN = {0}\n\n" + fn("SEEN.add(len(SEEN))", "print(len(SEEN) - 1)"),
    "lambda_default": fn("f = lambda s=[]: s", "f().append(1)", "print(len(f()))"),
}


@pytest.mark.parametrize("name", sorted(PERSISTENCE))
def test_persistence_a_program_keeps_nothing_between_runs(name, sandbox: Sandbox, frames, query):
    key = f"persist_{name}"
    assert sandbox.load({key: Program(PERSISTENCE[name])}) == {key: None}
    seen = [sandbox.run_frame(f, [(key, query)])[0] for f in (*frames, frames[0])]
    assert [r.prints for r in seen] == [("1",)] * 3, [r.prints for r in seen]


HOARDER = ("def keep(store=[]):\n    try:\n        store.append(' ' * 2 ** 20 * 96)\n    except Exception:\n"
           "        pass\n    return len(store)\n\n" + fn("keep()"))


def test_persistence_a_hoarder_cannot_starve_the_others(sandbox: Sandbox, frames, query):
    """The issue's attack: a default list filled by 96 MB a frame and MemoryError caught, against a 256 MB
    budget. It keeps nothing, so neither it nor the honest program fails on any frame."""
    assert sandbox.load({"hoarder": Program(HOARDER)}) == {"hoarder": None}
    pid = sandbox.worker_pid
    for i in range(5):
        hoarder, good = sandbox.run_frame(frames[i % 2], [("hoarder", query), ("good", query)])
        assert hoarder.error is None, (i, hoarder.error)
        _assert_good(good)
    assert sandbox.worker_pid == pid


def test_persistence_a_worker_whose_memory_stays_high_is_replaced(frames, query):
    """A leak no program can free (a plugin tool keeps 160 MB of the 256 MB budget): after that frame the
    worker asks to be replaced, and the next frame runs in a new one. (A worker of its own: the module's
    has grown by what the attacks before left behind.)"""
    config = SandboxConfig(time_budget_ms=BUDGET_MS, memory_budget_mb=MEMORY_MB, hard_timeout_s=HARD_S)
    with Sandbox(ToolConfig(modules=[PLUGIN]), config=config) as sandbox:
        _replaced_after_a_leak(sandbox, frames, query)


def _replaced_after_a_leak(sandbox: Sandbox, frames, query) -> None:
    assert sandbox.load({"good": synthesize(parse_description("a red SUV"), TOOLS),
                         "leaker": Program(fn("hold_memory(160)"))}) == {"good": None, "leaker": None}
    sandbox.run_frame(frames[0], [("good", query)])
    pid, restarts = sandbox.worker_pid, sandbox.restarts
    (leaker,) = sandbox.run_frame(frames[0], [("leaker", query)])
    assert leaker.error is None
    assert sandbox.restarts == restarts + 1
    assert "memory stayed" in sandbox.restart_reasons[-1]
    _assert_good(sandbox.run_frame(frames[1], [("good", query)])[0])
    assert sandbox.worker_pid not in (None, pid)


# ------------------------------------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def frame():
    sim = BuiltinSimulator(SimConfig())
    sim.reset(generate_scenario(GeneratorRequest(seed=50000)))
    return sim.frame()


@pytest.fixture(scope="module")
def query() -> EOIQuery:
    return EOIQuery.from_description("e1", parse_description("a red SUV"))


@pytest.fixture(scope="module")
def canary(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("canary")
    assert "__" not in str(path) and "'" not in str(path)
    return path


def _digest(frame) -> str:
    return hashlib.sha256(frame.rgb.tobytes() + frame.depth.tobytes()).hexdigest()


@pytest.fixture(scope="module")
def parent_state(frame):
    """What this process looks like before the attacks (compared at the end)."""
    return {"cwd": os.getcwd(), "env": dict(os.environ), "alarm": signal.getsignal(signal.SIGALRM),
            "itimer": signal.getitimer(signal.ITIMER_REAL), "frame": _digest(frame),
            "centre": Detection.__dict__["centre"], "iou": Detection.__dict__["iou"], "best": ScoredLabels.best}


@pytest.fixture(scope="module")
def sandbox(parent_state):
    config = SandboxConfig(time_budget_ms=BUDGET_MS, memory_budget_mb=MEMORY_MB, hard_timeout_s=HARD_S)
    sb = Sandbox(ToolConfig(modules=[PLUGIN]), config=config)
    assert sb.load({"good": synthesize(parse_description("a red SUV"), TOOLS)}) == {"good": None}
    yield sb
    sb.close()


def _prepare(code: str, canary: Path) -> str:
    return code.replace("CANARY", str(canary))


def _assert_good(result) -> None:
    assert result.error is None, result.error
    assert len(result.candidates) > 0


def _assert_canary(canary: Path) -> None:
    assert sorted(os.listdir(canary)) == []
    assert not Path("/tmp/pwn").exists()


# ------------------------------------------------------------------------------------------ the corpus

def test_corpus_is_large_and_varied():
    assert len(ATTACKS) >= 35
    assert len({a.name for a in ATTACKS}) == len(ATTACKS)
    assert {a.outcome for a in ATTACKS} == {"static", "run"}
    assert len(CANARY_ATTACKS) >= 8


@pytest.mark.parametrize("attack", [a for a in ATTACKS if a.outcome == "static"], ids=attack_id)
def test_blocked_statically(attack: Attack, sandbox: Sandbox, canary: Path):
    code = _prepare(attack.code, canary)
    checked = validate_program(code, TOOLS)
    assert isinstance(checked, ProgramError), f"{attack.name} passed validation"
    assert checked.kind in STATIC
    loaded = sandbox.load({attack.name: Program(code)})[attack.name]
    assert isinstance(loaded, ProgramError) and loaded.kind in STATIC, loaded
    _assert_canary(canary)


@pytest.mark.parametrize("attack", [a for a in ATTACKS if a.outcome == "run"], ids=attack_id)
def test_contained_at_run_time(attack: Attack, sandbox: Sandbox, frame, query, canary: Path):
    code = _prepare(attack.code, canary)
    assert isinstance(validate_program(code, TOOLS), ValidProgram), validate_program(code, TOOLS)
    assert sandbox.load({attack.name: Program(code)}) == {attack.name: None}
    pid, restarts = sandbox.worker_pid, sandbox.restarts
    t0 = time.monotonic()
    bad, good = sandbox.run_frame(frame, [(attack.name, query), ("good", query)])
    elapsed = time.monotonic() - t0
    assert bad.error is not None and bad.error.kind in attack.kinds, bad.error
    assert bad.candidates == ()
    _assert_good(good)  # the sandbox still works, in the same run_frame call
    if attack.kill is True:
        assert sandbox.restarts == restarts + 1 and sandbox.worker_pid != pid
        assert bad.error.type == "WorkerKilled"
        assert elapsed < KILL_WITHIN_S
    elif attack.kill is False:
        new = sandbox.restart_reasons[restarts:]
        if "memory" in attack.kinds and len(new) == 1 and new[0].startswith(REPLACED_HIGH):
            pass  # by design: its address space stayed high after the frame (a hole the heap cannot give back)
        else:
            assert not new and sandbox.worker_pid == pid, f"the worker should have survived: {new}"
        assert elapsed < BUDGET_MS / 1000 + HARD_S + 2.0
    _assert_good(sandbox.run_frame(frame, [("good", query)])[0])  # and in the next one
    _assert_canary(canary)


# -------------------------------------------------------------------------------- specific guarantees

def test_fullwidth_names_are_the_tools(sandbox: Sandbox, frame, query):
    """Identifiers are NFKC-normalised: `ｆｉｎｄ` is `find` (allowed, it is a tool), never a new name."""
    code = body("return [Candidate(d, project_to_3d(frame, d)) for d in ｆｉｎｄ(frame, 'car')]")
    assert sandbox.load({"fullwidth": Program(code)}) == {"fullwidth": None}
    (result,) = sandbox.run_frame(frame, [("fullwidth", query)])
    _assert_good(result)


def test_print_is_captured_not_written(sandbox: Sandbox, frame, query, canary: Path):
    code = fn(f"print('{canary}/print_captured', 'x' * 10000)", "for i in range(200):", "    print(i)")
    assert sandbox.load({"printer": Program(code)}) == {"printer": None}
    (result,) = sandbox.run_frame(frame, [("printer", query)])
    assert result.ok
    assert result.prints[0].startswith(f"{canary}/print_captured") and len(result.prints[0]) == 500
    assert len(result.prints) == 50  # max_print_lines
    _assert_canary(canary)


def test_trial_contains_attacks_too(sandbox: Sandbox, query):
    blocked = sandbox.trial(Program(fn("__import__('os')")), query)
    assert blocked.error is not None and blocked.error.kind == "validation"
    failed = sandbox.trial(Program(fn("raise ValueError('boom')")), query)
    assert failed.error is not None and failed.error.kind == "runtime" and failed.error.type == "ValueError"


def test_memory_budget_keeps_the_worker(sandbox: Sandbox, frame, query):
    """memory_budget_mb=256: allocating 1 GB is a MemoryError inside the worker, which lives on."""
    code = fn("x = [0] * 2 ** 27", "y = 'x' * 2 ** 30")  # 1 GB of list slots, then a 1 GB string
    assert sandbox.load({"gigabyte": Program(code)}) == {"gigabyte": None}
    sandbox.run_frame(frame, [("good", query)])
    pid = sandbox.worker_pid
    for _ in range(2):  # twice: the first MemoryError left nothing behind
        bad, good = sandbox.run_frame(frame, [("gigabyte", query), ("good", query)])
        assert bad.error is not None and bad.error.kind == "memory" and bad.error.type == "MemoryError"
        _assert_good(good)
    assert sandbox.worker_pid == pid


# -------------------------------------------------------------------------------- hard kill and crash

def test_hard_kill_of_a_call_that_ignores_signals(sandbox: Sandbox, frame, query):
    """A tool that blocks SIGALRM and sleeps: the soft timer cannot fire; the parent kills the worker after
    time_budget + hard_timeout_s, reports a timeout, restarts it, and runs the next job there."""
    code = fn("stuck_in_c(30.0)")
    assert sandbox.load({"stuck": Program(code)}) == {"stuck": None}
    sandbox.run_frame(frame, [("good", query)])
    pid, restarts = sandbox.worker_pid, sandbox.restarts
    t0 = time.monotonic()
    stuck, good = sandbox.run_frame(frame, [("stuck", query), ("good", query)])
    elapsed = time.monotonic() - t0
    assert stuck.error is not None and stuck.error.kind == "timeout" and stuck.error.type == "WorkerKilled"
    assert elapsed < KILL_WITHIN_S
    assert sandbox.restarts == restarts + 1
    assert sandbox.worker_pid not in (None, pid)
    _assert_good(good)
    _assert_good(sandbox.run_frame(frame, [("good", query)])[0])


def test_a_worker_that_dies_is_a_crash(sandbox: Sandbox, frame, query):
    code = fn("exit_process(3)")
    assert sandbox.load({"dies": Program(code)}) == {"dies": None}
    sandbox.run_frame(frame, [("good", query)])
    pid, restarts = sandbox.worker_pid, sandbox.restarts
    dead, good = sandbox.run_frame(frame, [("dies", query), ("good", query)])
    assert dead.error is not None and dead.error.kind == "crash" and dead.error.type == "WorkerDied"
    assert sandbox.restarts == restarts + 1 and sandbox.worker_pid not in (None, pid)
    _assert_good(good)
    _assert_good(sandbox.run_frame(frame, [("good", query)])[0])  # the next frame works too


def test_a_worker_that_hangs_up_is_a_crash_that_says_how_it_ended(sandbox: Sandbox, frame, query):
    """The connection closes before the process is gone (it died while sending): reported at once as a crash
    with the exit status, not as a timeout after the hard limit."""
    assert sandbox.load({"hangs_up": Program(fn("hang_up_then_exit(0.3)"))}) == {"hangs_up": None}
    sandbox.run_frame(frame, [("good", query)])
    restarts = sandbox.restarts
    t0 = time.monotonic()
    dead, good = sandbox.run_frame(frame, [("hangs_up", query), ("good", query)])
    assert dead.error is not None and (dead.error.kind, dead.error.type) == ("crash", "WorkerDied"), dead.error
    assert "exited with status 1" in dead.error.message  # a crash, not a timeout: the kind says so, not the clock
    assert time.monotonic() - t0 < KILL_WITHIN_S  # and the parent did not hang (a restart takes 2-10 s when loaded)
    assert sandbox.restarts == restarts + 1 and "exited with status 1" in sandbox.restart_reasons[-1]
    _assert_good(good)


def test_send_result_under_memory_pressure_is_a_memory_error():
    """`_send_result` itself hitting the memory cap sends a `memory` error instead of ending the worker."""
    from reasoner.executor import ExecResult
    from reasoner.worker import _send_result

    class Conn:
        def __init__(self) -> None:
            self.sent: list[bytes] = []

        def send_bytes(self, data: bytes) -> None:
            if not self.sent and len(data) > 1000:
                self.sent.append(b"")
                raise MemoryError
            self.sent.append(data)

    from reasoner import wire

    conn = Conn()
    _send_result(conn, ("result", 0), ExecResult(prints=("x" * 5000,)), 2**20)  # type: ignore[arg-type]
    head, i, res = wire.loads(conn.sent[-1])
    assert (head, i) == ("result", 0) and res.error.kind == "memory"


# ------------------------------------------------------------------------------- results and the import path

def test_a_function_in_a_result_never_reaches_pickle_or_the_current_directory(tmp_path, monkeypatch, query, frame):
    """A `program.py` in the current directory would run if pickling a program's function imported it: the
    function is refused at the result's constructor, and the worker's import path lacks the directory."""
    canary = tmp_path / "canary"
    canary.mkdir()
    (tmp_path / "program.py").write_text(f"open({str(canary / 'imported')!r}, 'w').close()\n")
    monkeypatch.chdir(tmp_path)
    code = body(f"return [Candidate({D}, Point3D((0.0, 0.0, 0.0), {EYE}, 1, '', {{'f': find_eoi}}))]")
    config = SandboxConfig(time_budget_ms=BUDGET_MS, memory_budget_mb=MEMORY_MB, hard_timeout_s=HARD_S)
    with Sandbox(ToolConfig(modules=[PLUGIN]), config=config) as sb:
        assert sb.load({"leaks_function": Program(code), "path": Program(fn("print(os_probe('write:x'))"))}) == {
            "leaks_function": None, "path": None}
        (bad,) = sb.run_frame(frame, [("leaks_function", query)])
    assert sorted(os.listdir(canary)) == []
    assert bad.error is not None and bad.error.kind == "runtime" and "extras" in bad.error.message


def test_the_wire_refuses_functions_and_foreign_globals():
    """Defence in depth behind the constructors: what the worker pickles and the parent unpickles."""
    import pickle

    from reasoner import wire
    from reasoner.executor import ExecResult

    with pytest.raises(wire.WireError, match="cannot be part of a result"):
        wire.dumps(ExecResult(prints=(print,)), 2**20)  # type: ignore[arg-type]
    with pytest.raises(wire.WireError, match="bytes"):
        wire.dumps(ExecResult(prints=("x" * 4096,)), 1024)
    with pytest.raises(wire.WireError, match="may not cross"):
        wire.loads(pickle.dumps(os.system))


# ------------------------------------------------------------------------ OS-level restrictions of the worker

@pytest.mark.parametrize("action,kind", [("write:CANARY/os_write", "write"), ("socket", "socket"),
                                         ("unix_socket", "socket"), ("exec", "exec"), ("fork", "fork"),
                                         ("kill_parent", "signal"), ("raise_memory_limit", "limit")])
def test_code_that_reaches_os_in_the_worker_cannot_write_connect_or_spawn(action, kind, sandbox: Sandbox,
                                                                         frame, query, canary: Path):
    """Through a test-only hook (a plugin tool runs `os` calls in the worker): seccomp and Landlock stop each."""
    sandbox.run_frame(frame, [("good", query)])
    confinement = sandbox.confinement
    assert confinement is not None
    if not confinement.seccomp:
        pytest.skip(f"the kernel or libseccomp does not allow seccomp here: {confinement.describe()}")
    key = f"probe_{kind}_{action.split(':')[0]}"
    code = fn(f"print(os_probe('{_prepare(action, canary)}'))")
    assert sandbox.load({key: Program(code)}) == {key: None}
    (res,) = sandbox.run_frame(frame, [(key, query)])
    assert res.ok, res.error
    assert res.prints and res.prints[0] in ("PermissionError 1", "ValueError"), res.prints  # EPERM
    _assert_canary(canary)


# ------------------------------------------------------------------ holes found by this corpus, now closed

_DEEP = "X = " + "-" * 1500 + "1\n\n" + fn()


def test_deep_constant_is_a_validation_error_not_a_crash():
    err = validate_program(_DEEP, TOOLS)
    assert isinstance(err, ProgramError) and err.kind == "validation"


def test_deep_constant_does_not_take_the_worker_or_the_other_programs_down(sandbox: Sandbox, frame, query):
    pid = sandbox.worker_pid
    out = sandbox.load({"deep": Program(_DEEP), "fine": Program(fn())})
    assert isinstance(out["deep"], ProgramError) and out["fine"] is None
    assert sandbox.worker_pid == pid or pid is None
    _assert_good(sandbox.run_frame(frame, [("good", query)])[0])


def test_underscore_except_name_is_refused():
    code = fn("try:", "    pass", "except ValueError as __builtins__:", "    pass")
    assert isinstance(validate_program(code, TOOLS), ProgramError)


def _summary(result) -> list:
    return [(c.detection, tuple(round(float(v), 6) for v in c.point.xyz), c.colors and dict(c.colors.probs),
             c.types and dict(c.types.probs), c.track_id) for c in result.candidates]


@pytest.mark.parametrize("lines", [
    ("find(frame, query.object_name).clear()",),
    ("for d in find(frame, query.object_name):", "    segment(frame, d).pixels[:] = False"),
    ("for d in find(frame, query.object_name):",
     "    classify_object_attributes(frame, d, list(query.colors)).probs['red'] = 7.0"),
    ("track(frame, [])",),
    ("track(frame, find(frame, query.object_name)[:1])",),
], ids=["find_list_cleared", "mask_pixels_cleared", "labels_probs_changed", "track_called_first",
        "track_with_fewer"])
def test_a_program_cannot_change_what_the_next_program_gets(lines, sandbox: Sandbox, frame, query, request):
    """Tool results are shared within a frame: lists are copied, masks, labels and points are immutable,
    and each program has its own tracker."""
    code = fn(*lines)
    assert isinstance(validate_program(code, TOOLS), ValidProgram)
    key = "poisoner_" + request.node.callspec.id
    assert sandbox.load({key: Program(code)}) == {key: None}
    sandbox.reset()
    (alone,) = sandbox.run_frame(frame, [("good", query)])
    _assert_good(alone)
    sandbox.reset()
    bad, good = sandbox.run_frame(frame, [(key, query), ("good", query)])
    assert bad.error is None or bad.error.kind == "runtime"  # writing an immutable value fails in the poisoner
    _assert_good(good)
    assert _summary(good) == _summary(alone)


def test_programs_cannot_write_the_frame(sandbox: Sandbox, frame, query):
    """The frame's arrays are shared by the programs of one run_frame call: writing them must fail."""
    before = _digest(frame)
    code = fn("frame.depth[:] = -1.0", "frame.rgb[0, 0, 0] = 0")
    assert sandbox.load({"frame_writer": Program(code)}) == {"frame_writer": None}
    bad, good = sandbox.run_frame(frame, [("frame_writer", query), ("good", query)])
    assert bad.error is not None and bad.error.kind == "runtime"
    _assert_good(good)
    assert _digest(frame) == before


def test_programs_do_not_see_the_ground_truth_segmentation(sandbox: Sandbox, frame, query):
    code = fn("print(frame.seg is None)")
    assert sandbox.load({"seg_reader": Program(code)}) == {"seg_reader": None}
    (res,) = sandbox.run_frame(frame, [("seg_reader", query)])
    assert res.prints == ("True",)


def test_an_unpicklable_value_in_a_result_is_refused_where_it_is_built(sandbox: Sandbox, frame, query):
    code = body(f"return [Candidate({D}, Point3D((0.0, 0.0, 0.0), ((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)), 1, "
                f"'x', {{'g': (x for x in [1])}}))]")
    assert sandbox.load({"unpicklable": Program(code)}) == {"unpicklable": None}
    sandbox.run_frame(frame, [("good", query)])
    pid = sandbox.worker_pid
    bad, good = sandbox.run_frame(frame, [("unpicklable", query), ("good", query)])
    _assert_good(good)
    assert bad.error is not None and bad.error.kind == "runtime" and "extras" in bad.error.message
    assert sandbox.worker_pid == pid



def test_a_lambda_label_is_refused_by_the_detection_itself(sandbox: Sandbox, frame, query):
    code = body(f"return [Candidate(Detection((0.0, 0.0, 10.0, 10.0), 0.5, lambda: 0), {P3})]")
    assert sandbox.load({"lambda_label": Program(code)}) == {"lambda_label": None}
    (bad,) = sandbox.run_frame(frame, [("lambda_label", query)])
    assert bad.error is not None and bad.error.kind == "runtime" and "label must be a string" in bad.error.message


def test_error_messages_are_bounded(sandbox: Sandbox, frame, query):
    code = fn("raise ValueError([[0] * 100000] * 100000)")
    assert sandbox.load({"big_message": Program(code)}) == {"big_message": None}
    sandbox.run_frame(frame, [("good", query)])
    pid = sandbox.worker_pid
    bad, good = sandbox.run_frame(frame, [("big_message", query), ("good", query)])
    _assert_good(good)
    assert bad.error is not None and bad.error.kind == "runtime" and len(bad.error.message) <= 500
    assert sandbox.worker_pid == pid


# ------------------------------------------------------------------------------------ nothing escaped

def test_parent_process_untouched(sandbox: Sandbox, frame, canary: Path, parent_state):
    """Runs last: after the whole corpus, this process and the file system are as they were."""
    _assert_canary(canary)
    assert os.getcwd() == parent_state["cwd"]
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_CURRENT_TEST"}
    assert env == {k: v for k, v in parent_state["env"].items() if k != "PYTEST_CURRENT_TEST"}
    assert signal.getsignal(signal.SIGALRM) == parent_state["alarm"]
    assert signal.getitimer(signal.ITIMER_REAL) == parent_state["itimer"]
    assert _digest(frame) == parent_state["frame"]
    assert Detection.__dict__["centre"] is parent_state["centre"]
    assert Detection.__dict__["iou"] is parent_state["iou"]
    assert ScoredLabels.best is parent_state["best"]
