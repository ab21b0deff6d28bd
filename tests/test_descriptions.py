"""EOI descriptions -> sympy formulas: parsing, templates, exact match probabilities."""

from __future__ import annotations

import itertools

import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.descriptions import (ARTICLES, CONJUNCTIONS, DISJUNCTIONS, NEGATIONS, DescriptionError, color_symbol,
                                  parse_description, type_symbol)
from mission.vocabulary import (CAR_COLORS, CAR_TYPES, COLOR_CLASSES, COLOR_SYNONYMS, FUNCTION_WORDS, PAINT_RGB,
                                TYPE_SYNONYMS)

R, B, G, W, K, S = (color_symbol(c) for c in ("red", "blue", "green", "white", "black", "silver"))
DARK = K | B | G | R
SUV, SEDAN = type_symbol("suv"), type_symbol("sedan")


def equivalent(a: sympy.Basic, b: sympy.Basic) -> bool:
    return not sympy.satisfiable(sympy.Xor(a, b))


@pytest.mark.parametrize("text, formula", [
    ("a red SUV", R & SUV),
    ("A Red suv.", R & SUV),
    ("a blue or green sedan", (B | G) & SEDAN),
    ("a car that is not white", ~W),
    ("a non-white sport utility vehicle", ~W & SUV),
    ("a red SUV or a blue sedan", (R & SUV) | (B & SEDAN)),
    ("a red SUV or blue sedan", (R & SUV) | (B & SEDAN)),
    ("an SUV or sedan that is red", R & (SUV | SEDAN)),
    ("a grey saloon", color_symbol("silver") & SEDAN),
    ("any car except a white one", ~W),
    ("a sedan that is neither red nor blue", SEDAN & ~(R | B)),
    ("the crimson crossover", R & SUV),
    ("a dark-coloured sedan", DARK & SEDAN),
    ("a dark car", DARK),
    ("a car that is not dark", ~DARK),
    ("a dark or white SUV", (DARK | W) & SUV),
    ("the silver 4x4", S & SUV),
    ("a four-by-four that is painted black", K & SUV),
    ("a dark blue SUV", B & SUV),
    ("a light grey saloon", S & SEDAN),
    ("a light-coloured car", W | S | color_symbol("yellow")),
])
def test_descriptions_compile_to_their_formula(text: str, formula: sympy.Basic) -> None:
    assert equivalent(parse_description(text).formula, formula)


@pytest.mark.parametrize("text, phrase", [
    ("a car", "names no colour"),
    ("", "non-empty"),
    ("a red and white car", "can never match"),
    ("a car that is not", "names no colour"),
    ("a red or not red car", "matches every car"),
])
def test_bad_descriptions_say_why(text: str, phrase: str) -> None:
    with pytest.raises(DescriptionError, match=phrase):
        parse_description(text)


@pytest.mark.parametrize("text, words", [
    ("the crimson crossover parked near the house", ["parked", "near", "house"]),
    ("a purple sedan", ["purple"]),
    ("a red hatchback", ["hatchback"]),
    ("a redish sedans", ["redish", "sedans"]),
    ("something shiny", ["something", "shiny"]),
    ("a silver SUV with a roof rack", ["roof", "rack"]),
    ("une voiture rouge", ["une", "voiture", "rouge"]),
])
def test_an_unknown_word_is_an_error_that_names_it(text: str, words: list[str]) -> None:
    """Never broaden a description by dropping a word: 'a purple sedan' is not 'a sedan'."""
    with pytest.raises(DescriptionError, match="unknown word") as err:
        parse_description(text)
    for w in words:
        assert f"'{w}'" in str(err.value)


def test_function_words_are_the_only_words_not_used() -> None:
    assert parse_description("a dark-coloured sedan").ignored == ("coloured",)
    assert parse_description("a car that is not white").ignored == ("car", "that")
    assert parse_description("a dark blue SUV").ignored == ("dark",)  # the shade of the colour after it
    assert parse_description("a red SUV").ignored == ()


def _luminance(color: str) -> float:
    lin = [c / 255 / 12.92 if c / 255 <= 0.04045 else ((c / 255 + 0.055) / 1.055) ** 2.4 for c in PAINT_RGB[color]]
    return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]


def test_colour_classes_follow_the_paint_luminance() -> None:
    """'dark' is every paint colour darker than 0.2 relative luminance, 'light'/'pale' every one above 0.3."""
    assert set(COLOR_CLASSES["dark"]) == {c for c in CAR_COLORS if _luminance(c) < 0.2}
    assert set(COLOR_CLASSES["light"]) == set(COLOR_CLASSES["pale"]) == {c for c in CAR_COLORS if _luminance(c) > 0.3}


def test_same_shape_shares_a_template_and_differs_in_params() -> None:
    a, b = parse_description("a red SUV"), parse_description("a blue sedan")
    assert a.template == b.template == "c0 & t0"
    assert a.params == {"c0": "red", "t0": "suv"} and b.params == {"c0": "blue", "t0": "sedan"}
    assert parse_description("a red sedan or a blue SUV").template == parse_description("a red SUV or a blue sedan").template
    assert parse_description("a blue or green sedan").template != a.template
    assert parse_description("a car that is not white").template == "~c0"


def test_match_probability_is_exact() -> None:
    d = parse_description("a red SUV")
    assert d.match_probability({"red": 0.6, "orange": 0.4}, {"suv": 0.5, "sedan": 0.5}) == pytest.approx(0.3)
    blue_green = parse_description("a blue or green sedan")
    assert blue_green.match_probability({"blue": 0.2, "green": 0.3, "red": 0.5}, {"sedan": 0.9, "suv": 0.1}) == \
        pytest.approx(0.45)
    assert parse_description("not white").match_probability({"white": 0.25, "silver": 0.75}, None) == pytest.approx(0.75)
    assert parse_description("a red car").match_probability(None, None) == pytest.approx(1 / len(CAR_COLORS))
    with pytest.raises(ValueError, match="unknown colour"):
        d.match_probability({"purple": 1.0}, None)


# -------------------------------------------------------------------------------- property-based

colors = st.sampled_from(CAR_COLORS)
types = st.sampled_from(CAR_TYPES)
#: What each colour unit of a generated phrase means: a colour, or a colour class ("dark").
COLOR_UNITS = {**{c: (c,) for c in CAR_COLORS}, **COLOR_CLASSES}


@st.composite
def phrase_units(draw: st.DrawFn) -> tuple[list[str], sympy.Basic]:
    """An English noun phrase as its units (a multi-word synonym is one unit) and its intended formula."""
    cs = draw(st.lists(st.sampled_from(sorted(COLOR_UNITS)), min_size=0, max_size=3, unique=True))
    ts = draw(st.lists(types, min_size=0 if cs else 1, max_size=2, unique=True))
    neg_c = bool(cs) and draw(st.booleans())

    def word(x: str, syn: dict[str, str]) -> str:
        return draw(st.sampled_from([k for k, v in syn.items() if v == x])) if x in syn.values() else x

    def joined(xs: list[str], syn: dict[str, str]) -> list[str]:
        out: list[str] = []
        for x in xs:
            out += ["or", word(x, syn)] if out else [word(x, syn)]
        return out

    c_units, t_units = joined(cs, COLOR_SYNONYMS), joined(ts, TYPE_SYNONYMS) or ["car"]
    f_c = sympy.Or(*[color_symbol(c) for x in cs for c in COLOR_UNITS[x]]) if cs else sympy.true
    f_t = sympy.Or(*[type_symbol(t) for t in ts]) if ts else sympy.true
    if neg_c:
        return ["a", *t_units, "that", "is", "not", *c_units], sympy.And(f_t, sympy.Not(f_c))
    return ["a", *c_units, *t_units], sympy.And(f_c, f_t)


@st.composite
def phrase(draw: st.DrawFn) -> tuple[str, sympy.Basic]:
    """An English noun phrase and its intended formula."""
    units, formula = draw(phrase_units())
    return " ".join(units), formula


@st.composite
def description_units(draw: st.DrawFn, max_phrases: int = 3) -> tuple[list[str], sympy.Basic]:
    """One to `max_phrases` phrases joined by 'or', as units, and the intended formula."""
    phrases = draw(st.lists(phrase_units(), min_size=1, max_size=max_phrases))
    units: list[str] = []
    for u, _ in phrases:
        units += ["or", *u] if units else u
    return units, sympy.Or(*[f for _, f in phrases])


ONEHOT = [(c, t) for c in CAR_COLORS for t in CAR_TYPES]


def matching(formula: sympy.Basic) -> set[tuple[str, str]]:
    """The (colour, type) pairs that satisfy a formula."""
    return {(c, t) for c, t in ONEHOT if bool(formula.subs({**{color_symbol(x): x == c for x in CAR_COLORS},
                                                             **{type_symbol(x): x == t for x in CAR_TYPES}}))}


@settings(max_examples=150, deadline=None)
@given(st.lists(phrase(), min_size=1, max_size=3))
def test_generated_descriptions_parse_to_the_intended_formula(phrases: list[tuple[str, sympy.Basic]]) -> None:
    text = " or ".join(p for p, _ in phrases)
    truth = matching(sympy.Or(*[f for _, f in phrases]))
    if not truth or len(truth) == len(ONEHOT):
        with pytest.raises(DescriptionError):
            parse_description(text)
        return
    d = parse_description(text)
    assert {(c, t) for c, t in ONEHOT if d.holds(c, t)} == truth


def _insert(units: list[str], words: list[tuple[int, str]]) -> list[str]:
    out = list(units)
    for at, w in sorted(words, key=lambda x: -x[0]):
        out.insert(min(at, len(out)), w)
    return out


@settings(max_examples=100, deadline=None)
@given(description_units(), st.lists(st.tuples(st.integers(0, 30), st.sampled_from(sorted(FUNCTION_WORDS))),
                                     max_size=4))
def test_function_words_anywhere_change_nothing(described, fillers) -> None:
    """A function word between two units ('a red car SUV that is') keeps the formula, and is listed as not used."""
    units, want = described
    truth = matching(want)
    if not truth or len(truth) == len(ONEHOT):
        return
    d = parse_description(" ".join(_insert(units, fillers)))
    assert {(c, t) for c, t in ONEHOT if d.holds(c, t)} == truth
    assert all(w in d.ignored for _, w in fillers if w != "is")  # "is" before "not" is the negation "is not"


#: Every word of every phrase the parser knows (so that an inserted word cannot complete one, like "but" + "not").
KNOWN_WORDS = {w for p in (*COLOR_SYNONYMS, *TYPE_SYNONYMS, *COLOR_CLASSES, *NEGATIONS, *DISJUNCTIONS, *ARTICLES,
                           *CONJUNCTIONS, *FUNCTION_WORDS) for w in p.split()}


@settings(max_examples=100, deadline=None)
@given(description_units(max_phrases=2), st.integers(0, 30),
       st.text("abcdefghijklmnopqrstuvwxyzé", min_size=1, max_size=9).filter(lambda w: w not in KNOWN_WORDS))
def test_an_unknown_word_anywhere_is_named(described, at: int, word: str) -> None:
    """However well-formed the rest, one word the vocabulary does not know makes the description an error naming it."""
    units, _ = described
    with pytest.raises(DescriptionError, match=f"unknown word.*'{word}'"):
        parse_description(" ".join(_insert(units, [(at, word)])))


@settings(max_examples=100, deadline=None)
@given(st.lists(phrase(), min_size=1, max_size=2), st.permutations(CAR_COLORS), st.permutations(CAR_TYPES))
def test_renaming_attributes_keeps_the_template(phrases, color_perm, type_perm) -> None:
    text = " or ".join(p for p, _ in phrases)
    try:
        d = parse_description(text)
    except DescriptionError:
        return
    cmap, tmap = dict(zip(CAR_COLORS, color_perm)), dict(zip(CAR_TYPES, type_perm))
    renamed = d.formula.xreplace({**{color_symbol(c): color_symbol(cmap[c]) for c in CAR_COLORS},
                                  **{type_symbol(t): type_symbol(tmap[t]) for t in CAR_TYPES}})
    other = type(d)(text, renamed)
    assert other.template == d.template


@settings(max_examples=100, deadline=None)
@given(st.dictionaries(colors, st.floats(0.01, 1), min_size=1), st.dictionaries(types, st.floats(0.01, 1), min_size=1),
       st.lists(phrase(), min_size=1, max_size=2))
def test_match_probability_equals_enumeration(pc, pt, phrases) -> None:
    try:
        d = parse_description(" or ".join(p for p, _ in phrases))
    except DescriptionError:
        return
    zc, zt = sum(pc.values()), sum(pt.values())
    want = sum(pc.get(c, 0) / zc * pt.get(t, 0) / zt for c, t in itertools.product(CAR_COLORS, CAR_TYPES) if d.holds(c, t))
    assert d.match_probability(pc, pt) == pytest.approx(want)
    assert 0.0 <= d.match_probability(pc, pt) <= 1.0
