"""EOI descriptions as symbolic formulas: sympy logic over attribute predicates (`color_red & type_suv`).

"a blue or green sedan" -> `(color_blue | color_green) & type_sedan`; "a car that is not white" ->
`~color_white`; "a red SUV or a blue sedan" -> `(color_red & type_suv) | (color_blue & type_sedan)`;
"a dark-coloured sedan" -> `(color_black | color_blue | color_green | color_red) & type_sedan`.
Every word must be known to the vocabulary (an attribute, a colour class, a negation, "or", an
article, or a function word such as "car", "that", "coloured"); any other word is an error that
names it, so a description is never silently broadened. The reasoner, GRiD and the world model
share this form; `match_probability` is the exact probability of the formula when colour and type
are independent categorical variables (a car has one of each).
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property

import sympy
from sympy.logic.boolalg import Boolean, BooleanFalse, BooleanTrue

from .vocabulary import CAR_COLORS, CAR_TYPES, COLOR_CLASSES, COLOR_SYNONYMS, FUNCTION_WORDS, TYPE_SYNONYMS

#: Words that negate the attribute (group) after them.
NEGATIONS = ("not", "non", "except", "excluding", "but not", "other than", "isn't", "is not", "neither")
#: Words that join alternatives.
DISJUNCTIONS = ("or", "either", "nor")
#: Words that begin a new noun phrase ("... or a blue sedan").
ARTICLES = ("a", "an", "the", "any", "some")
CONJUNCTIONS = ("and", "with", "also")


class DescriptionError(ValueError):
    """A description cannot be turned into a formula (an unknown word, names no attribute, or can never match)."""


def color_symbol(color: str) -> sympy.Symbol:
    return sympy.Symbol(f"color_{color}")


def type_symbol(car_type: str) -> sympy.Symbol:
    return sympy.Symbol(f"type_{car_type}")


COLOR_SYMBOLS = {c: color_symbol(c) for c in CAR_COLORS}
TYPE_SYMBOLS = {t: type_symbol(t) for t in CAR_TYPES}


@dataclass(frozen=True)
class _Tok:
    kind: str  # "color", "type", "or", "and", "not", "article"
    values: tuple[str, ...]
    shade: bool = False  # a colour class ("dark"), the shade of the colour right after it
    span: tuple[int, int] = (0, 0)


def _phrases() -> list[tuple[str, str, tuple[str, ...]]]:
    out = [(p, "color", (v,)) for p, v in COLOR_SYNONYMS.items()]
    out += [(p, "type", (v,)) for p, v in TYPE_SYNONYMS.items()]
    out += [(p, "shade", vs) for p, vs in COLOR_CLASSES.items()]
    out += [(p, "not", (p,)) for p in NEGATIONS] + [(p, "or", (p,)) for p in DISJUNCTIONS]
    out += [(p, "article", (p,)) for p in ARTICLES] + [(p, "and", (p,)) for p in CONJUNCTIONS]
    return sorted(out, key=lambda x: -len(x[0]))


_PHRASES = _phrases()
_PHRASE_RE = re.compile(r"\b(" + "|".join(re.escape(p) for p, _, _ in _PHRASES) + r")\b")
_KIND = {p: (k, v) for p, k, v in reversed(_PHRASES)}
_WORD_RE = re.compile(r"[^\W_]+(?:'[^\W_]+)*")


def _normalise(text: str) -> str:
    """Lower case; hyphens and slashes as spaces ("non-white", "dark-coloured"), one space between words."""
    low = text.lower().replace("\u2019", "'").replace("\u00d7", "x")
    return re.sub(r"\s+", " ", re.sub(r"[-/]", " ", low)).strip()


@dataclass(frozen=True)
class _Words:
    tokens: list[_Tok]
    ignored: list[str]  # function words, and shades before a colour
    unknown: list[str]  # words the vocabulary does not know


def _tokens(text: str) -> _Words:
    """Known phrases as tokens, in order; function words as ignored; every other word as unknown."""
    low = _normalise(text)
    toks: list[_Tok] = []
    ignored: list[str] = []
    unknown: list[str] = []

    def others(chunk: str) -> None:
        for w in _WORD_RE.findall(chunk):
            (ignored if w in FUNCTION_WORDS else unknown).append(w)

    pos = 0
    for m in _PHRASE_RE.finditer(low):
        others(low[pos:m.start()])
        kind, values = _KIND[m.group(1)]
        toks.append(_Tok("color" if kind == "shade" else kind, values, kind == "shade", m.span()))
        pos = m.end()
    others(low[pos:])
    out: list[_Tok] = []
    for i, t in enumerate(toks):  # "dark blue": the shade of blue, which names blue
        nxt = toks[i + 1] if i + 1 < len(toks) else None
        adjacent = nxt is not None and not low[t.span[1]:nxt.span[0]].strip()
        if t.shade and adjacent and nxt is not None and nxt.kind == "color" and not nxt.shade:
            ignored.append(low[t.span[0]:t.span[1]])
            continue
        out.append(t)
    return _Words(out, ignored, unknown)


class _Parser:
    """expr := phrase (OR phrase)*; phrase := factor+ (conjunction); factor := NOT* group;
    group := atom (OR atom)* of one category. An OR followed by an article, or between atoms of
    different categories, separates phrases; otherwise it joins atoms of one category."""

    def __init__(self, toks: list[_Tok], text: str) -> None:
        self.toks = [t for t in toks if t.kind != "and"] if toks else []
        self.text = text
        self.i = 0

    def peek(self, k: int = 0) -> _Tok | None:
        j = self.i + k
        return self.toks[j] if j < len(self.toks) else None

    def parse(self) -> Boolean:
        phrases = [self.phrase()]
        while self.peek() is not None:
            t = self.peek()
            if t is not None and t.kind == "or":
                self.i += 1
                continue
            phrases.append(self.phrase())
        return sympy.Or(*[p for p in phrases if p is not None])

    def phrase(self) -> Boolean:
        factors: list[Boolean] = []
        while (t := self.peek()) is not None:
            if t.kind == "article":
                self.i += 1
                if factors:
                    break
                continue
            if t.kind == "or":
                if factors:
                    break
                self.i += 1
                continue
            if t.kind in ("color", "type", "not"):
                f = self.factor()
                factors.append(f)
                continue
            self.i += 1
        if not factors:
            raise DescriptionError(f"{self.text!r}: an alternative names no colour or type")
        return sympy.And(*factors)

    def factor(self) -> Boolean:
        negate = False
        while (t := self.peek()) is not None and (t.kind == "not" or (negate and t.kind == "article")):
            if t.kind == "not":
                negate = not negate
            self.i += 1
        t = self.peek()
        if t is None or t.kind not in ("color", "type"):
            raise DescriptionError(f"{self.text!r}: a negation must be followed by a colour or type")
        kind = t.kind
        atoms = list(t.values)
        self.i += 1
        while True:
            a, b = self.peek(), self.peek(1)
            if a is not None and a.kind == "or" and b is not None and b.kind == kind:
                atoms += b.values
                self.i += 2
                continue
            break
        sym = color_symbol if kind == "color" else type_symbol
        group = sympy.Or(*[sym(v) for v in atoms])
        return sympy.Not(group) if negate else group


def _atoms(formula: Boolean, prefix: str) -> tuple[str, ...]:
    return tuple(sorted(s.name[len(prefix):] for s in formula.free_symbols if s.name.startswith(prefix)))


@dataclass(frozen=True)
class Description:
    """An EOI description and its formula; `template` is its shape with attributes abstracted
    (`c0 & t0` for both "a red SUV" and "a blue sedan") and `params` fills the template's slots;
    `ignored` are the words that carry no attribute meaning (function words, a shade before a colour)."""

    text: str
    formula: Boolean
    ignored: tuple[str, ...] = ()

    @property
    def colors(self) -> tuple[str, ...]:
        """The colours the formula mentions (positively or negatively)."""
        return _atoms(self.formula, "color_")

    @property
    def types(self) -> tuple[str, ...]:
        return _atoms(self.formula, "type_")

    @cached_property
    def _slots(self) -> tuple[dict[sympy.Symbol, sympy.Symbol], dict[str, str]]:
        """Attribute -> slot mapping that gives the smallest template text, so isomorphic shapes share one.

        Atoms are first ordered by a name-free signature (the operators above each occurrence); only
        atoms with equal signatures are permuted, within a bounded budget."""
        sig: dict[sympy.Symbol, list[tuple[str, ...]]] = {}

        def walk(node: sympy.Basic, path: tuple[str, ...]) -> None:
            if isinstance(node, sympy.Symbol):
                sig.setdefault(node, []).append(path)
                return
            for a in node.args:
                walk(a, (*path, f"{type(node).__name__}/{len(node.args)}"))

        walk(self.formula, ())

        def groups(prefix: str) -> list[list[sympy.Symbol]]:
            atoms = sorted((a for a in sig if a.name.startswith(prefix)), key=lambda a: (sorted(sig[a]), a.name))
            out: list[list[sympy.Symbol]] = []
            for a in atoms:
                if out and sorted(sig[out[-1][0]]) == sorted(sig[a]):
                    out[-1].append(a)
                else:
                    out.append([a])
            return out

        def orders(gs: list[list[sympy.Symbol]]) -> list[tuple[sympy.Symbol, ...]]:
            """Every order that permutes only equal-signature atoms; none when that is too many (a partial
            set would depend on the names, and the canonical traversal below is used alone)."""
            if math.prod(math.factorial(len(g)) for g in gs) > 120:
                return []
            seqs: list[tuple[sympy.Symbol, ...]] = [()]
            for g in gs:
                seqs = [s + p for s in seqs for p in itertools.permutations(g)]
            return seqs

        def skey(node: sympy.Basic) -> tuple:  # name-free: an atom is known by its category and signature
            if isinstance(node, sympy.Symbol):
                return ("S", node.name.split("_", 1)[0], tuple(sorted(sig[node])))
            return (type(node).__name__, tuple(sorted(skey(a) for a in node.args)))

        seen: list[sympy.Symbol] = []

        def canonical(node: sympy.Basic) -> None:  # children in a name-free order; atoms numbered as met
            if isinstance(node, sympy.Symbol):
                if node not in seen:
                    seen.append(node)
                return
            for a in sorted(node.args, key=skey):
                canonical(a)

        canonical(self.formula)
        traversal = ([tuple(a for a in seen if a.name.startswith("color_"))],
                     [tuple(a for a in seen if a.name.startswith("type_"))])
        best: tuple[str, dict[sympy.Symbol, sympy.Symbol]] | None = None
        colour_orders, type_orders = orders(groups("color_")), orders(groups("type_"))
        if not colour_orders or not type_orders:
            colour_orders, type_orders = traversal
        for co in colour_orders:
            for to in type_orders:
                mapping = {s: sympy.Symbol(f"c{i}") for i, s in enumerate(co)}
                mapping.update({s: sympy.Symbol(f"t{i}") for i, s in enumerate(to)})
                text = sympy.sstr(self.formula.xreplace(mapping))
                if best is None or text < best[0]:
                    best = (text, mapping)
        assert best is not None
        params = {slot.name: s.name.split("_", 1)[1] for s, slot in best[1].items()}
        return best[1], dict(sorted(params.items()))

    @property
    def template(self) -> str:
        """The formula's shape, attributes replaced by slots c0, c1, ..., t0, ... (a cache key part)."""
        return sympy.sstr(self.formula.xreplace(self._slots[0]))

    @property
    def params(self) -> dict[str, str]:
        """Slot -> attribute value for this description."""
        return dict(self._slots[1])

    @cached_property
    def formula_text(self) -> str:
        return sympy.sstr(self.formula)

    @cached_property
    def _true_pairs(self) -> tuple[tuple[str, str], ...]:
        """Every (colour, type) the formula holds for, colours then types in vocabulary order."""
        return tuple((c, t) for c in CAR_COLORS for t in CAR_TYPES if self.holds(c, t))

    @cached_property
    def _evaluate(self) -> Callable[..., bool]:
        symbols = list(COLOR_SYMBOLS.values()) + list(TYPE_SYMBOLS.values())
        return sympy.lambdify(symbols, self.formula, modules="math")

    def holds(self, color: str, car_type: str) -> bool:
        """Whether a car of this colour and type matches."""
        if color not in COLOR_SYMBOLS or car_type not in TYPE_SYMBOLS:
            raise ValueError(f"unknown colour/type {color!r}/{car_type!r}")
        args = [c == color for c in CAR_COLORS] + [t == car_type for t in CAR_TYPES]
        return bool(self._evaluate(*args))

    def match_probability(self, colors: Mapping[str, float] | None, types: Mapping[str, float] | None) -> float:
        """Exact P(formula) for independent colour and type distributions (None: uniform); labels
        missing from a distribution get probability 0, and each distribution is renormalised."""
        pc = _distribution(colors, CAR_COLORS, "colour")
        pt = _distribution(types, CAR_TYPES, "type")
        total = sum(pc[c] * pt[t] for c, t in self._true_pairs if pc[c] and pt[t])  # the same terms, same order
        return float(min(1.0, max(0.0, total)))  # rounding can put a sure match a hair above 1


def _distribution(p: Mapping[str, float] | None, labels: tuple[str, ...], what: str) -> dict[str, float]:
    if p is None:
        return {lab: 1.0 / len(labels) for lab in labels}
    unknown = sorted(set(p) - set(labels))
    if unknown:
        raise ValueError(f"unknown {what} label(s) {unknown}; known: {list(labels)}")
    raw = {lab: float(p.get(lab, 0.0)) for lab in labels}
    if any(v < 0 for v in raw.values()) or sum(raw.values()) <= 0:
        raise ValueError(f"{what} probabilities must be non-negative with a positive sum, got {dict(p)}")
    total = sum(raw.values())
    return {k: v / total for k, v in raw.items()}


def parse_description(text: str) -> Description:
    """The formula of a free-text EOI description; DescriptionError when it uses a word the vocabulary
    does not know (naming it), names no colour or type, or when no car could ever match it ("a red and
    white car": a car has one colour)."""
    if not isinstance(text, str) or not text.strip():
        raise DescriptionError("a description must be non-empty text")
    words = _tokens(text)
    if words.unknown:
        unknown = ", ".join(f"'{w}'" for w in dict.fromkeys(words.unknown))
        raise DescriptionError(
            f"{text!r}: unknown word(s) {unknown}; the vocabulary knows the colours {', '.join(CAR_COLORS)}, the "
            f"colour classes {', '.join(COLOR_CLASSES)} and the types {', '.join(CAR_TYPES)} (synonyms and function "
            "words: mission/vocabulary.py), and a word it does not know is never ignored")
    toks = words.tokens
    if not any(t.kind in ("color", "type") for t in toks):
        raise DescriptionError(f"{text!r} names no colour ({', '.join(CAR_COLORS)}) or type "
                               f"({', '.join(CAR_TYPES)}), synonyms included")
    formula = _Parser(toks, text).parse()
    d = Description(text, formula, tuple(words.ignored))
    if isinstance(formula, BooleanFalse) or not any(d.holds(c, t) for c in CAR_COLORS for t in CAR_TYPES):
        raise DescriptionError(f"{text!r} can never match: a car has exactly one colour and one type "
                               f"(formula {sympy.sstr(formula)}; did you mean 'or'?)")
    if isinstance(formula, BooleanTrue) or all(d.holds(c, t) for c in CAR_COLORS for t in CAR_TYPES):
        raise DescriptionError(f"{text!r} matches every car (formula {sympy.sstr(formula)})")
    return d
