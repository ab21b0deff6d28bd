"""The car attribute vocabulary: types, colours, their synonyms and reference colours."""

from __future__ import annotations

import re
from dataclasses import dataclass

CAR_TYPES: tuple[str, ...] = ("sedan", "suv")
CAR_COLORS: tuple[str, ...] = ("red", "orange", "yellow", "green", "blue", "white", "black", "silver")

#: Words (lower case, possibly multi-word) that name a car type.
TYPE_SYNONYMS: dict[str, str] = {
    "sedan": "sedan",
    "saloon": "sedan",
    "suv": "suv",
    "sport utility vehicle": "suv",
    "sports utility vehicle": "suv",
    "crossover": "suv",
    "4x4": "suv",
    "4 x 4": "suv",
    "4 by 4": "suv",
    "four by four": "suv",
}

#: Words that name a colour.
COLOR_SYNONYMS: dict[str, str] = {
    **{c: c for c in CAR_COLORS},
    "grey": "silver",
    "gray": "silver",
    "crimson": "red",
    "scarlet": "red",
    "navy": "blue",
}

#: Words that name a class of colours (a disjunction of the colours listed). "dark" and "light" follow
#: the relative luminance of the paint colours (PAINT_RGB): dark below 0.2, light above 0.3 (orange,
#: 0.29, is neither). Directly before a colour ("dark blue", "light grey") such a word is the shade of
#: that colour and names the colour alone: the vocabulary has one shade of each colour.
COLOR_CLASSES: dict[str, tuple[str, ...]] = {
    "dark": ("black", "blue", "green", "red"),
    "light": ("white", "silver", "yellow"),
    "pale": ("white", "silver", "yellow"),
}

#: Words that carry no attribute meaning in a description: the head noun of any car, relative
#: pronouns, copulas and "coloured" ("a dark-coloured sedan" is a dark sedan). Every other word a
#: description uses must be known (an attribute, a class, a negation, "or", an article) or it is an
#: error that names the word: meaning is never dropped silently.
FUNCTION_WORDS: frozenset[str] = frozenset({
    "car", "vehicle", "automobile", "one", "that", "which", "is", "it", "its", "has", "in", "of",
    "coloured", "colored", "colour", "color", "painted", "paint",
})

#: sRGB reference paint colours (0-255) used by the simulator.
PAINT_RGB: dict[str, tuple[int, int, int]] = {
    "red": (178, 24, 24),
    "orange": (232, 112, 24),
    "yellow": (236, 204, 36),
    "green": (34, 122, 48),
    "blue": (32, 66, 176),
    "white": (236, 236, 232),
    "black": (22, 22, 24),
    "silver": (158, 162, 168),
}

#: Colours a weak classifier (or a person at dusk) confuses: the near misses of the generator.
NEIGHBOUR_COLORS: dict[str, tuple[str, ...]] = {
    "red": ("orange",),
    "orange": ("red", "yellow"),
    "yellow": ("orange",),
    "green": ("blue",),
    "blue": ("green",),
    "white": ("silver",),
    "silver": ("white", "black"),
    "black": ("silver",),
}


@dataclass(frozen=True)
class NamedAttributes:
    """The car attributes that a free-text description names."""

    colors: frozenset[str]
    types: frozenset[str]

    @property
    def empty(self) -> bool:
        return not self.colors and not self.types


def _phrase_pattern(phrases: dict[str, str]) -> re.Pattern[str]:
    alternatives = sorted(phrases, key=len, reverse=True)
    return re.compile(r"\b(" + "|".join(re.escape(p) for p in alternatives) + r")\b")


_TYPE_RE = _phrase_pattern(TYPE_SYNONYMS)
_COLOR_RE = _phrase_pattern(COLOR_SYNONYMS)


def named_attributes(description: str) -> NamedAttributes:
    """Return the colours and types a description names (by whole words, synonyms included)."""
    text = description.lower()
    types = frozenset(TYPE_SYNONYMS[m] for m in _TYPE_RE.findall(text))
    colors = frozenset(COLOR_SYNONYMS[m] for m in _COLOR_RE.findall(text))
    return NamedAttributes(colors=colors, types=types)


def describe(color: str, car_type: str, type_word: str | None = None) -> str:
    """A description of a car: 'a red SUV', 'an orange sedan' (type_word replaces the type's name)."""
    article = "an" if color[0] in "aeiou" else "a"
    return f"{article} {color} {type_word or ('SUV' if car_type == 'suv' else car_type)}"
