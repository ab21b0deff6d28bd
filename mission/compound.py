"""Compound EOI descriptions for the generator: disjunction, negation and synonyms, each with the cars a
wrong reading of it would pick (the distractors the generator parks beside the truth)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .descriptions import parse_description
from .vocabulary import CAR_COLORS, CAR_TYPES, COLOR_CLASSES, COLOR_SYNONYMS, NEIGHBOUR_COLORS, TYPE_SYNONYMS

#: The forms a compound description takes, in the order `compound_description` tries them.
FORMS = ("either", "not-type", "class-not", "synonym")

Pair = tuple[str, str]  # (type, colour), as the generator's combos


@dataclass(frozen=True)
class CompoundDescription:
    """A description of the truth car, the (type, colour) pairs it matches, and those a wrong reading matches."""

    text: str
    form: str
    pairs: frozenset[Pair]
    misreadings: tuple[Pair, ...]


def _article(word: str) -> str:
    return "an" if word[0] in "aeiou" or word == "SUV" else "a"


def _type_name(car_type: str) -> str:
    return "SUV" if car_type == "suv" else car_type


def _synonyms(table: dict[str, str], value: str) -> list[str]:
    return sorted(w for w, v in table.items() if v == value and w != value and w != value.lower())


def _other_type(car_type: str) -> str:
    return next(t for t in CAR_TYPES if t != car_type)


def compound_forms(car_type: str, color: str) -> list[tuple[str, str, list[Pair]]]:
    """(form, text, misreadings) of every compound description of a (type, colour) car."""
    out: list[tuple[str, str, list[Pair]]] = []
    for other in NEIGHBOUR_COLORS[color]:  # "a blue or green sedan"; misread "blue (anything) or green sedan"
        for first, second in ((color, other), (other, color)):
            out.append(("either", f"{_article(first)} {first} or {second} {_type_name(car_type)}",
                        [(_other_type(car_type), first)]))
    not_type = _other_type(car_type)  # "a red car that is not an SUV"; misread without the negation
    out.append(("not-type", f"{_article(color)} {color} car that is not {_article(_type_name(not_type))} "
                            f"{_type_name(not_type)}", [(not_type, color)]))
    for word, members in COLOR_CLASSES.items():  # "a light sedan that is not white"; misread without it
        if word != "pale" and color in members:
            for excluded in members:
                if excluded != color:
                    out.append(("class-not", f"{_article(word)} {word} {_type_name(car_type)} that is not {excluded}",
                                [(car_type, excluded)]))
    colours = _synonyms(COLOR_SYNONYMS, color) or [color]  # "a crimson saloon": a near colour is its trap
    types = _synonyms(TYPE_SYNONYMS, car_type) + ([_type_name(car_type)] if car_type == "suv" else [])
    for c in colours:
        for t in types:
            if (c, t) != (color, _type_name(car_type)):
                out.append(("synonym", f"{_article(c)} {c} {t}", [(car_type, n) for n in NEIGHBOUR_COLORS[color]]))
    return out


def compound_description(rng: np.random.Generator, car_type: str, color: str,
                         allowed: frozenset[Pair]) -> CompoundDescription | None:
    """A compound description of a (type, colour) car, its form drawn at random, whose every matching pair is
    in `allowed` (so the truth stays the only match); None when no form qualifies."""
    by_form: dict[str, list[CompoundDescription]] = {}
    for form, text, misread in compound_forms(car_type, color):
        d = parse_description(text)
        pairs = frozenset((t, c) for c in CAR_COLORS for t in CAR_TYPES if d.holds(c, t))
        assert (car_type, color) in pairs, text
        if pairs <= allowed:
            by_form.setdefault(form, []).append(CompoundDescription(text, form, pairs, tuple(misread)))
    forms = [f for f in FORMS if f in by_form]
    if not forms:
        return None
    options = by_form[forms[int(rng.integers(len(forms)))]]
    return options[int(rng.integers(len(options)))]
