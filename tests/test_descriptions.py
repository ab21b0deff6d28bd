"""EOI descriptions -> sympy formulas: parsing, templates, exact match probabilities."""

from __future__ import annotations

import itertools

import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.descriptions import DescriptionError, color_symbol, parse_description, type_symbol
from mission.vocabulary import CAR_COLORS, CAR_TYPES, COLOR_SYNONYMS, TYPE_SYNONYMS

R, B, G, W = (color_symbol(c) for c in ("red", "blue", "green", "white"))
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
    ("the crimson crossover parked near the house", R & SUV),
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


@st.composite
def phrase(draw: st.DrawFn) -> tuple[str, sympy.Basic]:
    """An English noun phrase and its intended formula."""
    cs = draw(st.lists(colors, min_size=0, max_size=3, unique=True))
    ts = draw(st.lists(types, min_size=0 if cs else 1, max_size=2, unique=True))
    neg_c = bool(cs) and draw(st.booleans())
    words = lambda xs, syn: [draw(st.sampled_from([k for k, v in syn.items() if v == x])) for x in xs]  # noqa: E731
    c_text = " or ".join(words(cs, COLOR_SYNONYMS))
    t_text = " or ".join(words(ts, TYPE_SYNONYMS))
    f_c = sympy.Or(*[color_symbol(c) for c in cs]) if cs else sympy.true
    f_t = sympy.Or(*[type_symbol(t) for t in ts]) if ts else sympy.true
    if neg_c:
        text = f"a {t_text or 'car'} that is not {c_text}"
        return text, sympy.And(f_t, sympy.Not(f_c))
    return f"a {c_text} {t_text or 'car'}".replace("  ", " "), sympy.And(f_c, f_t)


@settings(max_examples=150)
@given(st.lists(phrase(), min_size=1, max_size=3))
def test_generated_descriptions_parse_to_the_intended_formula(phrases: list[tuple[str, sympy.Basic]]) -> None:
    text = " or ".join(p for p, _ in phrases)
    want = sympy.Or(*[f for _, f in phrases])
    onehot = [(c, t) for c in CAR_COLORS for t in CAR_TYPES]
    truth = {(c, t) for c, t in onehot if bool(want.subs({**{color_symbol(x): x == c for x in CAR_COLORS},
                                                          **{type_symbol(x): x == t for x in CAR_TYPES}}))}
    if not truth or len(truth) == len(onehot):
        with pytest.raises(DescriptionError):
            parse_description(text)
        return
    d = parse_description(text)
    assert {(c, t) for c, t in onehot if d.holds(c, t)} == truth


@settings(max_examples=100)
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


@settings(max_examples=100)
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
