"""Static validation of a program before anything runs: parse, AST allow-list, names, entry function.

Rules: only the node types below; no imports, classes, `global`, `with`, `finally`, `yield`,
`async`; no name or attribute that starts with an underscore, nor the introspection attributes
of the contract (frames, code, globals); only the program's own names, the tools, and the types,
exceptions and builtins of the contract (`reasoner.contract`); `except` clauses name the contract's
exception types (never bare, never BaseException); the module's top level holds only functions,
constant assignments and a docstring.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from dataclasses import dataclass

from .contract import PROGRAM_CONTRACT, ProgramContract
from .program import ProgramError

_ALLOWED_NODES: tuple[type[ast.AST], ...] = (
    ast.Module, ast.FunctionDef, ast.arguments, ast.arg, ast.Return, ast.Assign, ast.AugAssign, ast.AnnAssign,
    ast.For, ast.While, ast.If, ast.Break, ast.Continue, ast.Pass, ast.Expr, ast.Try, ast.ExceptHandler, ast.Raise,
    ast.Assert, ast.BoolOp, ast.BinOp, ast.UnaryOp, ast.Compare, ast.IfExp, ast.Call, ast.keyword, ast.Attribute,
    ast.Subscript, ast.Slice, ast.Name, ast.Constant, ast.List, ast.Tuple, ast.Dict, ast.Set, ast.ListComp,
    ast.DictComp, ast.SetComp, ast.GeneratorExp, ast.comprehension, ast.JoinedStr, ast.FormattedValue, ast.Starred,
    ast.Lambda, ast.NamedExpr, ast.Load, ast.Store, ast.Del, ast.And, ast.Or, ast.Not, ast.Invert, ast.UAdd,
    ast.USub, ast.Add, ast.Sub, ast.Mult, ast.Div, ast.FloorDiv, ast.Mod, ast.Pow, ast.MatMult, ast.BitAnd,
    ast.BitOr, ast.BitXor, ast.LShift, ast.RShift, ast.Eq, ast.NotEq, ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Is,
    ast.IsNot, ast.In, ast.NotIn,
)
_WHY = {
    ast.Import: "imports are not allowed", ast.ImportFrom: "imports are not allowed",
    ast.ClassDef: "classes are not allowed", ast.Global: "'global' is not allowed",
    ast.Nonlocal: "'nonlocal' is not allowed", ast.With: "'with' is not allowed",
    ast.AsyncFunctionDef: "async code is not allowed", ast.Await: "async code is not allowed",
    ast.Yield: "generators ('yield') are not allowed", ast.YieldFrom: "generators ('yield') are not allowed",
    ast.Delete: "'del' is not allowed", ast.Match: "'match' is not allowed",
}
_MAX_SOURCE_CHARS = 20_000


@dataclass(frozen=True)
class ValidProgram:
    """A program that passed validation, with the tools it calls."""

    tree: ast.Module
    tools_used: frozenset[str]


def _err(message: str, node: ast.AST | None = None, type_: str = "ValidationError") -> ProgramError:
    return ProgramError("validation", type_, message, getattr(node, "lineno", None))


def _assigned_names(tree: ast.AST) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and isinstance(node.ctx, (ast.Store, ast.Del)):
            names.add(node.id)
        elif isinstance(node, (ast.FunctionDef,)):
            names.add(node.name)
        elif isinstance(node, ast.arg):
            names.add(node.arg)
        elif isinstance(node, ast.ExceptHandler) and node.name:
            names.add(node.name)
    return names


def _check_top_level(tree: ast.Module, entry: str, args: tuple[str, ...]) -> ProgramError | None:
    for i, stmt in enumerate(tree.body):
        if isinstance(stmt, ast.FunctionDef):
            continue
        if isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and i == 0:
            continue
        if isinstance(stmt, (ast.Assign, ast.AnnAssign)) and _is_constant(stmt.value):
            continue
        return _err("the top level may only hold functions, constant assignments and a docstring", stmt)
    funcs = [s for s in tree.body if isinstance(s, ast.FunctionDef) and s.name == entry]
    if not funcs:
        return _err(f"the program must define a function '{entry}({', '.join(args)})'")
    a = funcs[0].args
    if len(a.posonlyargs) + len(a.args) != len(args) or a.vararg or a.kwarg or a.kwonlyargs:
        return _err(f"'{entry}' must take exactly {len(args)} arguments ({', '.join(args)})", funcs[0])
    if funcs[0].decorator_list or any(isinstance(s, ast.FunctionDef) and s.decorator_list for s in ast.walk(tree)):
        return _err("decorators are not allowed", funcs[0])
    return None


def _is_constant(node: ast.AST | None) -> bool:
    if node is None:
        return True
    if isinstance(node, ast.Constant):
        return True
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return all(_is_constant(e) for e in node.elts)
    if isinstance(node, ast.Dict):
        return all(_is_constant(k) and _is_constant(v) for k, v in zip(node.keys, node.values))
    if isinstance(node, ast.UnaryOp):
        return _is_constant(node.operand)
    return False


def validate_program(code: str, tools: Iterable[str], entry: str | None = None,
                     contract: ProgramContract = PROGRAM_CONTRACT) -> ValidProgram | ProgramError:
    """Check a program's source against the rules (module docstring) and the contract's names, with `tools`
    callable and `entry` (default: the contract's) as its entry function; the parsed tree or the first error."""
    try:
        return _validate(code, tools, entry or contract.entry, contract)
    except (RecursionError, MemoryError) as exc:
        return ProgramError("validation", type(exc).__name__, "the program is nested too deeply to check")


def _validate(code: str, tools: Iterable[str], entry: str, contract: ProgramContract) -> ValidProgram | ProgramError:
    if not isinstance(code, str) or not code.strip():
        return _err("the program is empty")
    if len(code) > _MAX_SOURCE_CHARS:
        return _err(f"the program is longer than {_MAX_SOURCE_CHARS} characters")
    try:
        tree = ast.parse(code, mode="exec")
    except SyntaxError as exc:
        return ProgramError("syntax", "SyntaxError", exc.msg or "invalid syntax", exc.lineno)
    except (ValueError, MemoryError, RecursionError) as exc:
        return ProgramError("syntax", type(exc).__name__, str(exc) or "cannot parse")
    tool_names = set(tools)
    shadowable = contract.names | tool_names
    allowed = shadowable | _assigned_names(tree)
    exceptions = contract.exception_names
    used: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, tuple(_WHY)):
            return _err(_WHY[type(node)], node)
        if not isinstance(node, _ALLOWED_NODES):
            return _err(f"'{type(node).__name__}' is not allowed in programs", node)
        if isinstance(node, ast.Try) and node.finalbody:
            return _err("'finally' is not allowed", node)
        if isinstance(node, ast.ExceptHandler):
            if node.name and (node.name.startswith("_") or node.name in shadowable):
                return _err(f"'{node.name}' cannot name a caught exception", node)
            if node.type is None:
                return _err("a bare 'except:' is not allowed; name the exception (e.g. 'except ToolError:')", node)
            kinds = node.type.elts if isinstance(node.type, ast.Tuple) else [node.type]
            for k in kinds:
                if not (isinstance(k, ast.Name) and k.id in exceptions):
                    return _err(f"may only catch {', '.join(exceptions)}", node)
        if isinstance(node, ast.Name):
            if node.id.startswith("_"):
                return _err(f"names starting with '_' are not allowed: '{node.id}'", node)
            if isinstance(node.ctx, ast.Load) and node.id not in allowed:
                return _err(f"unknown name '{node.id}': not a tool ({', '.join(sorted(tool_names))}), an allowed "
                            f"builtin or type, or a variable of the program", node, "NameError")
            if isinstance(node.ctx, ast.Store) and node.id in shadowable:
                return _err(f"'{node.id}' is a tool, builtin or type and cannot be reassigned", node)
            if node.id in tool_names:
                used.add(node.id)
        if isinstance(node, (ast.FunctionDef, ast.Lambda)):
            a = node.args
            if not all(_is_constant(d) for d in [*a.defaults, *a.kw_defaults] if d is not None):
                return _err("default argument values must be constants", node)
        if isinstance(node, (ast.FunctionDef, ast.arg)):
            name = node.name if isinstance(node, ast.FunctionDef) else node.arg
            if name.startswith("_") or name in shadowable:
                return _err(f"'{name}' cannot be used as a function or argument name", node)
        if isinstance(node, ast.Attribute):
            if not isinstance(node.ctx, ast.Load):
                return _err(f"assigning to attributes is not allowed ('.{node.attr} = ...')", node)
            if node.attr.startswith("_"):
                return _err(f"attributes starting with '_' are not allowed: '.{node.attr}'", node)
            if node.attr in contract.forbidden_attributes:
                return _err(f"attribute '.{node.attr}' is not allowed", node)
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and "__" in node.value:
            return _err("strings containing '__' are not allowed", node)
    problem = _check_top_level(tree, entry, contract.entry_args)
    if problem is not None:
        return problem
    return ValidProgram(tree, frozenset(used))

