"""Deterministic, offline parsing of a free-text mission instruction into a :class:`MissionSpec`.

The parser scans the text for cues (pattern matches) in reading order:

* object words (any synonym or plural of the label vocabulary in :mod:`vlpa_perception.labels`);
  they are targets unless an avoid cue ("avoid", "stay away from", "do not fly over", ...) came
  earlier in the same sentence and no target verb ("fly around", "visit", ...) came after it;
* lengths with units (m, ft, km; a bare number after "altitude"/"height" is taken as metres and
  said so; a negative number, "-50", "minus 50", "50 m below the ground", is INVALID_INPUT, never
  flown as its absolute value): orbit radius when "radius"/"distance" is next to it, take-off
  height when the clause is about taking off or climbing, else flight altitude; "AMSL"/"above
  sea level" switches the altitude frame to ``'amsl'``;
* a flight limit: "each flight at most 12 km", "flights of at most 5 km" (also "sorties",
  "up to", "no more/longer than"), or a battery time with a cruise speed, "the battery lasts 20
  minutes at 10 m/s" (a time without a speed is INSTRUCTION_NOT_UNDERSTOOD: nothing here knows
  the vehicle's speed); both given: the shorter;
* "fly around"/"orbit"/"circle" vs "fly over"; "return (home)"/"RTL" vs "do not return";
  "land" (at home: it implies returning, as does "land at the take-off point") vs "do not land";
  only "land there" / "land at the last target" lands where the route ends (on the last target,
  maybe a roof: nothing checks the spot), and "do not return" with a plain "land" is a
  contradiction (where to land is not said).

Nothing is guessed: no target class -> INSTRUCTION_NOT_UNDERSTOOD, conflicting options ->
CONTRADICTORY_INSTRUCTION, both with a message naming what was and was not understood. Numbers in
words ("one hundred metres") are not understood.
"""
from dataclasses import dataclass, field
import re

from .errors import PerceptionCode, PerceptionError
from .labels import LABEL_WORD_RE, lookup_label

FEET_TO_M = 0.3048

_TAKEOFF = r'take[- ]?off'
_NO_RETURN_RE = re.compile(
    r"\b(?:do not|don'?t|never|no need to|without|not to) (?:return(?:ing)?|come back|coming back"
    r"|go(?:ing)? back|fly(?:ing)? back|head(?:ing)? back|rtl)\b"
    r"|\bno (?:return|rtl)\b|\bone[- ]way\b")
_NO_LAND_RE = re.compile(
    r"\b(?:do not|don'?t|never|without|not to|no) land(?:ing)?\b"
    r"|\bkeep hovering\b|\bhover (?:at the end|there|afterwards)\b")
_LAND_HOME_RE = re.compile(
    r'\b(?:land(?:s|ing)?|touch(?:es|ing)? down)(?: back)? (?:at|on|near|in)'
    r' (?:the |its |your |our )?(?:home|base|start|launch|origin|departure|starting|'
    + _TAKEOFF + r')(?: point| position| site| pad| spot| location)?\b'
    r'|\bland(?:s|ing)? where (?:it|you|we|the \w+) (?:took off|started|take off|start)\b')
_LAND_THERE_RE = re.compile(
    r'\b(?:land(?:s|ing)?|touch(?:es|ing)? down) (?:right )?(?:there|on it'
    r'|at (?:the )?(?:last|final) (?:target|waypoint|point|stop|one|location|position)'
    r'|where (?:it|you|we|the \w+) (?:ends?|finish(?:es)?|stops?))\b')
_AVOID_RE = re.compile(
    r"\b(?:avoid(?:s|ing)?|stay(?:ing)? (?:away|clear|out)|keep(?:ing)? (?:away|clear|out|off)"
    r"|steer(?:ing)? clear|(?:do not|don'?t|never|not to|without|must not|should not|shouldn'?t)"
    r" (?:fly(?:ing)?|go(?:ing)?|pass(?:ing)?|cross(?:ing)?|enter(?:ing)?|overfly(?:ing)?)"
    r"(?: over| through| across| near| into| above)?|not (?:over|through|above|across)"
    r"|away from|clear of|bypass(?:es|ing)?|detour(?:ing)? around|no[- ]fly(?: zones?)?"
    r"|circumvent(?:s|ing)?|skirt(?:s|ing)?|dodg(?:e|es|ing)|obstacles?(?: are| is)?)\b")
_AROUND_RE = re.compile(
    r'\b(?:fly(?:ing)? (?:a circle |circles |loops )?around|go(?:ing)? around|orbit(?:s|ing)?'
    r'|circl(?:e|es|ing)(?: around)?|loiter(?:ing)? around|fly(?:ing)? circles? around'
    r'|ring around)\b')
_OVER_RE = re.compile(r'\b(?:fly(?:ing)? (?:over|above|across)|overfly(?:ing)?|pass(?:ing)? over'
                      r'|fly(?:ing)? directly over)\b')
_TARGET_VERB_RE = re.compile(
    r'\b(?:visit(?:s|ing)?|inspect(?:s|ing)?|survey(?:s|ing)?|photograph(?:s|ing)?|scan(?:s|ing)?'
    r'|check(?:s|ing)?|cover(?:s|ing)?|go(?:ing)? to|fly(?:ing)? to|reach(?:es|ing)?|monitor'
    r'|patrol|look at|film|capture|target(?:s|ing)?|waypoints? (?:at|on|over))\b')
_RETURN_RE = re.compile(
    r'\b(?:return(?:s|ing)?|come back|coming back|go(?:ing)? back|fly(?:ing)? back'
    r'|head(?:ing)? back|rtl|back to (?:home|base|the start|launch))\b')
_LAND_RE = re.compile(r'\b(?:land(?:s|ing)?|touch(?:es|ing)? down)\b')
_LENGTH_RE = re.compile(
    r'(?<![\w.])(-|(?:minus|negative) )?(\d+(?:\.\d+)?)\s*'
    r'(m|meters?|metres?|ft|feet|foot|km|kilometers?|kilometres?)?(?![\w])')
_BELOW_RE = re.compile(r'\s*(?:below|under(?:neath)?|beneath)\b(?: the)?'
                       r' (?:ground|surface|home|take[- ]?off|sea level|start)\b')
_ALT_WORD_RE = re.compile(r'\b(?:altitude|height|alt|elevation|agl|amsl|high)\b')
_AMSL_WORDS = r'\b(?:amsl|msl|above (?:mean )?sea level)\b'
_RELATIVE_WORDS = r'\b(?:agl|above (?:the )?(?:ground|home|take[- ]?off)|relative)\b'
_AMSL_RE = re.compile(r'^\s*' + _AMSL_WORDS)
_RADIUS_RE = re.compile(r'\b(?:radius|distance|away)\b')
_TAKEOFF_CTX_RE = re.compile(r'\b(?:' + _TAKEOFF + r'|climb(?:s|ing)?|ascend(?:s|ing)?|launch)\b')
_SENTENCE_RE = re.compile(r'[.;!?\n]+(?:\s|$)')
_FLIGHT_LIMIT_RE = re.compile(
    r'\b(?:(?:each|every|any|one|a|per|the) (?:flight|sortie)|flights|sorties)'
    r'(?: (?:is|are|must|should|can|may|be|of|lasts?|limited|to|long))*'
    r' (?:at most|up to|no (?:more|longer) than|not (?:more|longer) than|max(?:imum)?(?: of)?)'
    r' (\d+(?:\.\d+)?)\s*(km|kilomet(?:er|re)s?|m|met(?:er|re)s?|ft|feet)(?: long)?(?![\w])')
_BATTERY_RE = re.compile(
    r'\b(?:the )?battery (?:lasts?|life is|holds?|is good for|gives|allows)'
    r'(?: about| around| roughly| only)? (\d+(?:\.\d+)?)\s*(min(?:ute)?s?|h|hours?)(?![\w])')
_SPEED_RE = re.compile(r'(?:\b(?:at|of|speed|cruising|cruise) )?(\d+(?:\.\d+)?)\s*'
                       r'(m/s|km/h|kmh|kph)(?![\w/])')
_CLAUSE_BREAK_RE = re.compile(r'[,.;!?\n]|\bthen\b|\band\b|\bafter\b')

_STOPWORDS = frozenset("""
a an the each every all any of to at and then for with in on by from its it their them this that
these those is are be should must please create make generate plan flight mission quadcopter drone
uav copter aircraft vehicle fly flying height altitude point points position home take off
takeoff up as around over above near while also meters metres m ft feet km you we our your
me i can will would like want need let there here only finally first after before when where
which one some both other them s so ok please route path trajectory way back afterwards
""".split())


@dataclass
class MissionSpec:
    """What an instruction asks for. Altitudes and radii in metres; labels are canonical."""

    targets: list[str]
    obstacles: list[str] = field(default_factory=list)
    altitude_m: float = 100.0
    altitude_frame: str = 'relative'
    fly_around: bool = False
    orbit_radius_m: float = 30.0
    return_home: bool = False
    land: bool = False
    land_at_last_target: bool = False
    takeoff_altitude_m: float | None = None
    max_flight_m: float = 0.0  # longest flight, metres (0: no limit)
    recognised: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)


@dataclass
class _Scan:
    text: str
    mask: list[bool]
    recognised: list[str] = field(default_factory=list)

    def take(self, regex: re.Pattern) -> list[re.Match]:
        """All matches of regex in text not overlapping earlier takes; marks them taken."""
        found = []
        for match in regex.finditer(self.text):
            if any(self.mask[match.start():match.end()]):
                continue
            self.mask[match.start():match.end()] = [True] * (match.end() - match.start())
            found.append(match)
        return found

    def leftover_words(self) -> list[str]:
        words = re.finditer(r"[^\W\d_][\w'-]*", self.text)  # letters of any script
        return [w.group(0) for w in words
                if not any(self.mask[w.start():w.end()]) and w.group(0) not in _STOPWORDS]


def _contradiction(message: str, recognised: list[str]) -> PerceptionError:
    return PerceptionError(PerceptionCode.CONTRADICTORY_INSTRUCTION,
                           f"{message} (understood so far: {'; '.join(recognised) or 'nothing'})")


def _to_metres(value: float, unit: str | None) -> float:
    if unit in ('ft', 'feet', 'foot'):
        return value * FEET_TO_M
    if unit and unit.startswith('k'):
        return value * 1000.0
    return value


def _single_value(values: list[float], what: str, recognised: list[str]) -> float | None:
    distinct = sorted({round(v, 3) for v in values})
    if len(distinct) > 1:
        shown = ', '.join(f'{v:g} m' for v in distinct)
        raise _contradiction(f'several different {what} given: {shown}', recognised)
    return distinct[0] if distinct else None


def _scan_lengths(scan: _Scan, spec: MissionSpec, sentence_starts: list[int]) -> None:
    altitudes, radii, takeoffs = [], [], []
    previous_end = 0
    for match in scan.take(_LENGTH_RE):
        sign, value, unit = match.group(1), float(match.group(2)), match.group(3)
        start = max([s for s in sentence_starts if s <= match.start()] + [previous_end])
        previous_end = match.end()
        before = scan.text[start:match.start()]
        breaks = list(_CLAUSE_BREAK_RE.finditer(before))
        clause = before[breaks[-1].end():] if breaks else before
        after = scan.text[match.end():match.end() + 30]
        below = _BELOW_RE.match(after) if unit else None
        if sign or below:
            said = match.group(0).strip() + (below.group(0) if below else '')
            raise PerceptionError(
                PerceptionCode.INVALID_INPUT,
                f'"{said}" is a negative number: altitudes are heights above home (or above sea '
                'level with AMSL) and, like radii, must be positive')
        if unit is None and not _ALT_WORD_RE.search(clause[-25:]):
            scan.mask[match.start():match.end()] = [False] * (match.end() - match.start())
            continue
        metres = _to_metres(value, unit)
        unit_note = unit or 'm (no unit given, metres assumed)'
        if _RADIUS_RE.search(clause[-30:]) or _RADIUS_RE.match(after.strip()):
            radii.append(metres)
            scan.recognised.append(f'orbit radius {metres:g} m (from "{match.group(0)}")')
        elif _TAKEOFF_CTX_RE.search(clause):
            takeoffs.append(metres)
            scan.recognised.append(f'take-off altitude {metres:g} m (from {value:g} {unit_note})')
        else:
            altitudes.append(metres)
            frame = 'amsl' if _AMSL_RE.search(after) else 'relative'
            if frame == 'amsl':
                spec.altitude_frame = frame
            scan.recognised.append(f'altitude {metres:g} m {frame} (from {value:g} {unit_note})')
    scan.take(re.compile(_AMSL_WORDS + '|' + _RELATIVE_WORDS))
    altitude = _single_value(altitudes, 'altitudes', scan.recognised)
    radius = _single_value(radii, 'orbit radii', scan.recognised)
    takeoff = _single_value(takeoffs, 'take-off altitudes', scan.recognised)
    for value, what in ((altitude, 'altitude'), (radius, 'orbit radius'),
                        (takeoff, 'take-off altitude')):
        if value is not None and value <= 0:
            raise PerceptionError(PerceptionCode.INVALID_INPUT, f'{what} must be > 0 m')
    if altitude is not None:
        spec.altitude_m = altitude
    if radius is not None:
        spec.orbit_radius_m = radius
        spec.fly_around = True
    spec.takeoff_altitude_m = takeoff


def _scan_flight_limit(scan: _Scan, spec: MissionSpec) -> None:
    """Before the lengths: "12 km" of a flight limit is no altitude, "10 m/s" no "10 m"."""
    limits = []
    for match in scan.take(_FLIGHT_LIMIT_RE):
        limits.append(_to_metres(float(match.group(1)), match.group(2)))
        scan.recognised.append(f'flight limit {limits[-1]:g} m (from "{match.group(0)}")')
    battery = scan.take(_BATTERY_RE)
    if battery:
        speeds = scan.take(_SPEED_RE)
        said = battery[0].group(0)
        if not speeds:
            raise PerceptionError(
                PerceptionCode.INSTRUCTION_NOT_UNDERSTOOD,
                f'"{said}" is a flight time, and the planner limits a flight by its length: '
                'give the cruise speed too ("at 10 m/s") or the length ("each flight at most '
                '12 km")')
        per_s = [float(m.group(1)) / (1.0 if m.group(2) == 'm/s' else 3.6) for m in speeds]
        speed = _single_value(per_s, 'cruise speeds', scan.recognised)
        minutes = float(battery[0].group(1)) * (60.0 if battery[0].group(2)[0] == 'h' else 1.0)
        limits.append(minutes * 60.0 * speed)
        scan.recognised.append(f'flight limit {limits[-1]:g} m ({minutes:g} min at {speed:g} m/s, '
                               f'from "{said}" and "{speeds[0].group(0).strip()}")')
    if any(value <= 0 for value in limits):
        raise PerceptionError(PerceptionCode.INVALID_INPUT, 'a flight limit must be > 0 m')
    if battery and len(limits) > 1:
        spec.max_flight_m = min(limits)
    else:
        spec.max_flight_m = _single_value(limits, 'flight limits', scan.recognised) or 0.0


def _scan_options(scan: _Scan, spec: MissionSpec) -> None:
    no_return = scan.take(_NO_RETURN_RE)
    no_land = scan.take(_NO_LAND_RE)
    land_there = scan.take(_LAND_THERE_RE)
    land_home = scan.take(_LAND_HOME_RE)
    returns = scan.take(_RETURN_RE)
    lands = scan.take(_LAND_RE)
    if no_return and (returns or land_home):
        said = (returns or land_home)[0].group(0)
        raise _contradiction(f'"{no_return[0].group(0)}" contradicts "{said}"', scan.recognised)
    if no_land and (lands or land_home or land_there):
        said = (lands or land_home or land_there)[0].group(0)
        raise _contradiction(f'"{no_land[0].group(0)}" contradicts "{said}"', scan.recognised)
    if land_there and (returns or land_home):
        said = (returns or land_home)[0].group(0)
        raise _contradiction(f'"{land_there[0].group(0)}" contradicts "{said}"',
                             scan.recognised)
    if no_return and lands and not land_there:
        raise _contradiction(f'"{lands[0].group(0)}" lands at home, which "'
                             f'{no_return[0].group(0)}" rules out; say "land there" or "land at '
                             'the last target" to land where the route ends', scan.recognised)
    spec.land_at_last_target = bool(land_there)
    spec.land = bool(lands or land_home or land_there)
    spec.return_home = bool(returns or land_home or (lands and not land_there))
    if no_return:
        scan.recognised.append(f'no return (from "{no_return[0].group(0)}")')
    if no_land:
        scan.recognised.append(f'no landing (from "{no_land[0].group(0)}")')
    if returns:
        scan.recognised.append(f'return home (from "{returns[0].group(0)}")')
    if land_there:
        scan.recognised.append('land at the last target, wherever it is (a roof, ...) (from '
                               f'"{land_there[0].group(0)}")')
    elif land_home:
        scan.recognised.append(f'land at the take-off point (from "{land_home[0].group(0)}")')
    elif lands:
        scan.recognised.append(f'land at home, returning there (from "{lands[0].group(0)}")')


def _scan_objects(scan: _Scan, spec: MissionSpec) -> None:
    events = [(m.start(), 'avoid', m) for m in scan.take(_AVOID_RE)]
    around = scan.take(_AROUND_RE)
    over = scan.take(_OVER_RE)
    events += [(m.start(), 'around', m) for m in around]
    events += [(m.start(), 'over', m) for m in over]
    events += [(m.start(), 'verb', m) for m in scan.take(_TARGET_VERB_RE)]
    events += [(m.start(), 'label', m) for m in scan.take(LABEL_WORD_RE)]
    events += [(m.start(), 'stop', m) for m in _SENTENCE_RE.finditer(scan.text)]
    avoiding = False
    for _, kind, match in sorted(events, key=lambda e: e[0]):
        if kind == 'avoid':
            avoiding = True
        elif kind in ('around', 'over', 'verb', 'stop'):
            avoiding = False
        else:
            label = lookup_label(match.group(0))
            bucket, role = (spec.obstacles, 'obstacle') if avoiding else (spec.targets, 'target')
            if label not in bucket:
                bucket.append(label)
            scan.recognised.append(f'{role}: {label} (from "{match.group(0)}")')
    if around and over:
        raise _contradiction(f'"{around[0].group(0)}" contradicts "{over[0].group(0)}"',
                             scan.recognised)
    if over and spec.fly_around:
        raise _contradiction(f'an orbit radius contradicts "{over[0].group(0)}"',
                             scan.recognised)
    if around:
        spec.fly_around = True
        scan.recognised.append(f'fly around the targets (from "{around[0].group(0)}")')
    elif over:
        scan.recognised.append(f'fly over the targets (from "{over[0].group(0)}")')
    both = [label for label in spec.targets if label in spec.obstacles]
    if both:
        raise _contradiction(f'{", ".join(both)} asked for as both target and obstacle',
                             scan.recognised)


def parse_instruction(text: str, default_altitude_m: float = 100.0,
                      default_orbit_radius_m: float = 30.0) -> MissionSpec:
    """Parse a mission instruction; raises PerceptionError on empty, unclear or contradictory text.

    ``default_altitude_m`` (relative to home) and ``default_orbit_radius_m`` apply when the text
    gives none. ``MissionSpec.recognised`` lists what was understood and from which words;
    ``MissionSpec.ignored`` the content words that were not.
    """
    if not isinstance(text, str):
        raise PerceptionError(PerceptionCode.INVALID_INPUT,
                              f'instruction must be a str, got {type(text).__name__}')
    normalised = text.lower().replace('\u2019', "'").replace('\u2010', '-') \
        .replace('\u2212', '-')
    if not normalised.strip():
        raise PerceptionError(PerceptionCode.INSTRUCTION_NOT_UNDERSTOOD,
                              'the instruction is empty')
    scan = _Scan(normalised, [False] * len(normalised))
    spec = MissionSpec(targets=[], altitude_m=float(default_altitude_m),
                       orbit_radius_m=float(default_orbit_radius_m))
    sentence_starts = [0] + [m.end() for m in _SENTENCE_RE.finditer(normalised)]
    _scan_options(scan, spec)
    _scan_flight_limit(scan, spec)
    _scan_lengths(scan, spec, sentence_starts)
    _scan_objects(scan, spec)
    spec.ignored = scan.leftover_words()
    spec.recognised = scan.recognised
    if not spec.targets:
        understood = '; '.join(scan.recognised) or 'nothing'
        missing = ', '.join(repr(w) for w in spec.ignored) or 'none'
        english = '' if all(w.isascii() for w in spec.ignored) else \
            ' (these rules read English only; instruction_parser llm or remote_llm reads others)'
        raise PerceptionError(
            PerceptionCode.INSTRUCTION_NOT_UNDERSTOOD,
            f'no target object class recognised; understood: {understood}; '
            f'words not understood: {missing}{english}')
    return spec
