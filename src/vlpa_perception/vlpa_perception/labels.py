"""The label vocabulary shared by the instruction parser and the pointing backends.

Every object class has one canonical label (``building``, ``water``, ...). Synonyms and plurals of
the words people use ("houses", "barns", "ponds", "bodies of water") map to it. A backend is asked
for canonical labels only and prompts a model with the label's ``prompt_noun``.
"""
from dataclasses import dataclass
import re

from .errors import PerceptionCode, PerceptionError


@dataclass(frozen=True)
class LabelInfo:
    """One object class: its canonical name, the words that mean it, and its model prompt noun."""

    name: str
    synonyms: tuple[str, ...]
    prompt_noun: str


# Classes that are areas rather than objects: outlined, and merged across the windows of an
# area by their outlines (vlpa_perception.area).
AREA_LABELS = frozenset({'water', 'road', 'forest', 'field'})

VOCABULARY: tuple[LabelInfo, ...] = (
    LabelInfo('building', (
        'building', 'house', 'homes', 'barn', 'shed', 'warehouse', 'factory', 'church', 'school',
        'structure', 'roof', 'rooftop', 'hangar', 'garage', 'farmhouse', 'cabin', 'cottage',
        'residence', 'dwelling', 'hall', 'office building', 'apartment building', 'silo',
        'greenhouse', 'stadium', 'arena'), 'buildings'),
    LabelInfo('water', (
        'water', 'lake', 'pond', 'reservoir', 'water body', 'body of water', 'pool', 'lagoon',
        'river', 'stream', 'creek', 'canal', 'waterway', 'swamp', 'marsh', 'wetland'),
        'lakes and ponds'),
    LabelInfo('road', (
        'road', 'street', 'highway', 'motorway', 'freeway', 'avenue', 'roadway', 'interstate',
        'parking lot', 'car park', 'railway', 'railroad', 'rail track'), 'roads'),
    LabelInfo('forest', (
        'forest', 'wood', 'woodland', 'tree', 'grove', 'orchard', 'treeline', 'tree line'),
        'trees'),
    LabelInfo('field', ('field', 'farmland', 'meadow', 'crop field', 'pasture', 'cropland'),
              'fields'),
    LabelInfo('vehicle', ('vehicle', 'car', 'truck', 'bus', 'tractor'), 'vehicles'),
    LabelInfo('power_line', ('power line', 'powerline', 'pylon', 'transmission line',
                             'wind turbine', 'tower', 'antenna', 'mast'), 'towers and pylons'),
)

LABELS: dict[str, LabelInfo] = {info.name: info for info in VOCABULARY}

_IRREGULAR_PLURALS = {
    'bodies of water': 'body of water', 'bodies': 'body', 'woods': 'wood', 'stadia': 'stadium',
    'factories': 'factory', 'facilities': 'facility', 'residences': 'residence',
}


def _singular(phrase: str) -> str:
    words = phrase.split()
    last = words[-1]
    for plural, single in _IRREGULAR_PLURALS.items():
        if phrase == plural:
            return single
    if last in _IRREGULAR_PLURALS:
        words[-1] = _IRREGULAR_PLURALS[last]
    elif last.endswith('ies') and len(last) > 4:
        words[-1] = last[:-3] + 'y'
    elif last.endswith(('ches', 'shes', 'sses', 'xes')):
        words[-1] = last[:-2]
    elif last.endswith('s') and not last.endswith('ss'):
        words[-1] = last[:-1]
    return ' '.join(words)


_SYNONYM_TO_LABEL: dict[str, str] = {}
for _info in VOCABULARY:
    _SYNONYM_TO_LABEL[_info.name.replace('_', ' ')] = _info.name
    for _word in _info.synonyms:
        _SYNONYM_TO_LABEL[_word] = _info.name

# Longest phrases first, so "body of water" wins over "water" and "parking lot" over "lot".
_ALL_FORMS = sorted(
    {form for syn in _SYNONYM_TO_LABEL
     for form in (syn, syn + 's', syn + 'es', syn[:-1] + 'ies' if syn.endswith('y') else syn)}
    | set(_IRREGULAR_PLURALS),
    key=len, reverse=True)
LABEL_WORD_RE = re.compile(r'\b(' + '|'.join(re.escape(f) for f in _ALL_FORMS) + r')\b')


def lookup_label(word: str) -> str | None:
    """Canonical label of a word or phrase (any case, singular or plural), or None."""
    phrase = ' '.join(word.lower().replace('-', ' ').replace('_', ' ').split())
    if not phrase:
        return None
    if phrase in _SYNONYM_TO_LABEL:
        return _SYNONYM_TO_LABEL[phrase]
    return _SYNONYM_TO_LABEL.get(_singular(phrase))


def canonical_label(word: str) -> str:
    """Canonical label of ``word``; raises PerceptionError(UNKNOWN_LABEL) if it has none."""
    label = lookup_label(word)
    if label is None:
        known = ', '.join(sorted(LABELS))
        raise PerceptionError(PerceptionCode.UNKNOWN_LABEL,
                              f'unknown label {word!r}; known labels: {known}')
    return label
