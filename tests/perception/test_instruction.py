"""Instruction parsing: a corpus of phrasings with the mission each one must give."""
import pytest

from vlpa_perception.errors import PerceptionCode, PerceptionError
from vlpa_perception.instruction import parse_instruction

PAPER = ('Create a flight plan for the quadcopter to fly around each building at a height of '
         '100 m, return to home, and land at the take-off point. Avoid lakes.')

# (text, expected fields); fields not named keep their defaults (100 m relative, no orbit,
# no return, no landing, no take-off altitude, radius 30 m).
CORPUS = [
    (PAPER, dict(targets=['building'], obstacles=['water'], altitude_m=100.0, fly_around=True,
                 return_home=True, land=True)),
    ('Fly around every house at 50 m.', dict(targets=['building'], altitude_m=50.0,
                                             fly_around=True)),
    ('Visit all houses and barns at 300 ft, avoid lakes and roads.',
     dict(targets=['building'], obstacles=['water', 'road'], altitude_m=91.44)),
    ('Orbit the stadium with a radius of 50 m at 80 m AMSL.',
     dict(targets=['building'], fly_around=True, orbit_radius_m=50.0, altitude_m=80.0,
          altitude_frame='amsl')),
    ('Stay away from the river and photograph every warehouse. Take off to 20 m, then fly at '
     '60 m.', dict(targets=['building'], obstacles=['water'], altitude_m=60.0,
                   takeoff_altitude_m=20.0)),
    ('fly over the houses, do not fly over water, RTL',
     dict(targets=['building'], obstacles=['water'], return_home=True)),
    ('Survey buildings at altitude 50', dict(targets=['building'], altitude_m=50.0)),
    ('Inspect each barn from 40 metres and come back.',
     dict(targets=['building'], altitude_m=40.0, return_home=True)),
    ('Circle all sheds at 30 m radius, altitude 45 m, then return home and land.',
     dict(targets=['building'], fly_around=True, orbit_radius_m=30.0, altitude_m=45.0,
          return_home=True, land=True)),
    ('Please photograph the factories. Keep clear of ponds.',
     dict(targets=['building'], obstacles=['water'])),
    ('Go to every building, steer clear of the highway, land where you took off.',
     dict(targets=['building'], obstacles=['road'], return_home=True, land=True)),
    ('Avoid lakes. Fly around the houses at 120 m.',
     dict(targets=['building'], obstacles=['water'], fly_around=True, altitude_m=120.0)),
    ('Fly over each house at 200 feet and do not return.',
     dict(targets=['building'], altitude_m=60.96)),
    ('Map the forest at 80m, avoiding roads.',
     dict(targets=['forest'], obstacles=['road'], altitude_m=80.0)),
    ('Check all vehicles in the parking lot... ', dict(targets=['vehicle', 'road'])),
    ('Orbit each pylon at a distance of 25 m.',
     dict(targets=['power_line'], fly_around=True, orbit_radius_m=25.0)),
    ('Fly around each building; obstacles are lakes and rivers.',
     dict(targets=['building'], obstacles=['water'], fly_around=True)),
    ('Scan every greenhouse at 35 m and land at home.',
     dict(targets=['building'], altitude_m=35.0, return_home=True, land=True)),
    ('Visit the houses and land.', dict(targets=['building'], return_home=True, land=True)),
    ('Visit the houses and land there.',
     dict(targets=['building'], land=True, land_at_last_target=True)),
    ('Fly over each barn at 40 m, do not return, land at the last target.',
     dict(targets=['building'], altitude_m=40.0, land=True, land_at_last_target=True)),
    ('Fly to each church, avoid bodies of water, return to launch.',
     dict(targets=['building'], obstacles=['water'], return_home=True)),
    ('Fly around each building at a height of 100 m, return to home, and land at the take-off '
     'point.', dict(targets=['building'], fly_around=True, return_home=True, land=True)),
    ('FLY AROUND EACH BUILDING. AVOID LAKES.',
     dict(targets=['building'], obstacles=['water'], fly_around=True)),
    ('Circle the cottages with a 15 m radius and keep away from the creek.',
     dict(targets=['building'], obstacles=['water'], fly_around=True, orbit_radius_m=15.0)),
    ('Take-off altitude 10 m; survey the barns at 70 m; return.',
     dict(targets=['building'], takeoff_altitude_m=10.0, altitude_m=70.0, return_home=True)),
    ('Photograph every field at 0.1 km and go back home.',
     dict(targets=['field'], altitude_m=100.0, return_home=True)),
    ('Drone: houses only, 150 ft AGL.', dict(targets=['building'], altitude_m=45.72)),
    ('Inspect the warehouses without flying over the railway.',
     dict(targets=['building'], obstacles=['road'])),
    ('Fly around every roof at 90 m, do not land.',
     dict(targets=['building'], fly_around=True, altitude_m=90.0)),
    ('Overfly the farmhouses and bypass the swamp.',
     dict(targets=['building'], obstacles=['water'])),
    ('I need pictures of all the cabins; stay out of the marsh; land at the launch site.',
     dict(targets=['building'], obstacles=['water'], return_home=True, land=True)),
    ('Loiter around each hangar at 60 m, then head back.',
     dict(targets=['building'], fly_around=True, altitude_m=60.0, return_home=True)),
    ('Visit every tree at 25 m.', dict(targets=['forest'], altitude_m=25.0)),
    ('Fly over the buildings but not over the lakes.',
     dict(targets=['building'], obstacles=['water'])),
    ('Cover all buildings at 400 ft above sea level.',
     dict(targets=['building'], altitude_m=121.92, altitude_frame='amsl')),
    ('Monitor the reservoir at 100 m and return.',
     dict(targets=['water'], return_home=True)),
    ('fly around houses and barns, avoid roads and forests, return to base',
     dict(targets=['building'], obstacles=['road', 'forest'], fly_around=True,
          return_home=True)),
    ('Patrol the streets at 50 m; one-way trip.', dict(targets=['road'], altitude_m=50.0)),
    ('Climb to 15 m after take-off, visit each school at 40 m.',
     dict(targets=['building'], takeoff_altitude_m=15.0, altitude_m=40.0)),
    ('Orbit the arena, dodge the power lines, touch down at the start point.',
     dict(targets=['building'], obstacles=['power_line'], fly_around=True, return_home=True,
          land=True)),
    ('buildings', dict(targets=['building'])),
    ('Survey the residences and never fly over water; land back at the take-off point.',
     dict(targets=['building'], obstacles=['water'], return_home=True, land=True)),
    ('Go around each silo at 20 m radius and 50 m altitude.',
     dict(targets=['building'], fly_around=True, orbit_radius_m=20.0, altitude_m=50.0)),
]

NOT_UNDERSTOOD = ['', '   ', 'Fly to the moon.', 'Take off at 30 m and return home.',
                  'Avoid lakes.', 'Do a barrel roll over the windmills']

CONTRADICTORY = [
    'Land at the take-off point but do not return.',
    'Fly around each building at 100 m and at 120 m.',
    'Return home, then do not return.',
    'Visit every house and land, do not land.',
    'Fly around and fly over each building.',
    'Visit the buildings and avoid buildings.',
    'Fly over the barns with a radius of 20 m.',
    'Visit the houses, do not return, and land.',
    'Visit the houses, return home and land there.',
    'Visit the houses and land at the last target, do not land.',
]


def test_corpus_is_large_enough():
    assert len(CORPUS) >= 40


@pytest.mark.parametrize('text,expected', CORPUS, ids=[t[:40] for t, _ in CORPUS])
def test_corpus(text, expected):
    spec = parse_instruction(text)
    defaults = dict(obstacles=[], altitude_m=100.0, altitude_frame='relative', fly_around=False,
                    orbit_radius_m=30.0, return_home=False, land=False,
                    land_at_last_target=False, takeoff_altitude_m=None)
    for name, value in {**defaults, **expected}.items():
        got = getattr(spec, name)
        if isinstance(value, float):
            assert got == pytest.approx(value), name
        else:
            assert got == value, name
    assert spec.recognised


def test_paper_instruction_recognised_list_names_the_source_words():
    spec = parse_instruction(PAPER)
    text = ' | '.join(spec.recognised)
    assert 'lakes' in text and 'building' in text and '100 m' in text
    assert spec.ignored == []


def test_default_altitude_and_radius_parameters():
    spec = parse_instruction('Fly around each building.', default_altitude_m=42.0,
                             default_orbit_radius_m=12.5)
    assert spec.altitude_m == 42.0 and spec.orbit_radius_m == 12.5


@pytest.mark.parametrize('text', NOT_UNDERSTOOD)
def test_not_understood(text):
    with pytest.raises(PerceptionError) as info:
        parse_instruction(text)
    assert info.value.code == PerceptionCode.INSTRUCTION_NOT_UNDERSTOOD


def test_not_understood_message_says_what_was_and_was_not_recognised():
    with pytest.raises(PerceptionError) as info:
        parse_instruction('Avoid lakes and photograph the windmills at 50 m.')
    message = info.value.message
    assert 'obstacle: water' in message and 'altitude 50 m' in message
    assert "'windmills'" in message


@pytest.mark.parametrize('text', CONTRADICTORY)
def test_contradictory(text):
    with pytest.raises(PerceptionError) as info:
        parse_instruction(text)
    assert info.value.code == PerceptionCode.CONTRADICTORY_INSTRUCTION


def test_non_string_and_non_positive_altitude_are_invalid_input():
    for bad in (None, 42):
        with pytest.raises(PerceptionError) as info:
            parse_instruction(bad)
        assert info.value.code == PerceptionCode.INVALID_INPUT
    with pytest.raises(PerceptionError) as info:
        parse_instruction('Visit each house at 0 m.')
    assert info.value.code == PerceptionCode.INVALID_INPUT


@pytest.mark.parametrize('text, said', [
    ('Fly over each house at -50 m.', '-50 m'),
    ('Fly over each house at \u221250 m.', '-50 m'),
    ('Fly over each house at an altitude of -50.', '-50'),
    ('Visit the barns at minus 40 ft and return.', 'minus 40 ft'),
    ('Fly around each building with a radius of -20 m.', '-20 m'),
    ('Take off to -10 m, then visit every house at 60 m.', '-10 m'),
    ('Fly over each house 30 m below the ground.', '30 m below the ground'),
    ('Survey all barns at -100 m AMSL.', '-100 m'),
])
def test_negative_lengths_are_invalid_input_never_flown_positive(text, said):
    with pytest.raises(PerceptionError) as info:
        parse_instruction(text)
    assert info.value.code == PerceptionCode.INVALID_INPUT
    assert f'"{said}" is a negative number' in info.value.message


def test_hyphens_and_ranges_are_not_signs():
    spec = parse_instruction('Take-off to 30 m, then visit every house at 60 m.')
    assert (spec.takeoff_altitude_m, spec.altitude_m) == (30.0, 60.0)
    assert parse_instruction('Visit every house - 60 m high.').altitude_m == 60.0


def test_land_without_return_says_it_lands_at_home():
    spec = parse_instruction('Visit the houses and land.')
    assert any('land at home' in r for r in spec.recognised)
    with pytest.raises(PerceptionError) as info:
        parse_instruction('Visit the houses, do not return, and land.')
    assert '"land there"' in info.value.message


def test_an_instruction_in_another_script_names_its_words_and_says_english_only():
    with pytest.raises(PerceptionError) as caught:
        parse_instruction('Облетите каждое здание на высоте 100 м и вернитесь домой')
    assert caught.value.code == PerceptionCode.INSTRUCTION_NOT_UNDERSTOOD
    assert "'здание'" in caught.value.message and 'English only' in caught.value.message


@pytest.mark.parametrize('text, limit_m, altitude_m', [
    ('Fly over every house at 80 m, each flight at most 12 km, and come back.', 12000.0, 80.0),
    ('Visit all buildings at 60 m in flights of at most 5 km. Avoid lakes.', 5000.0, 60.0),
    ('Survey the barns at 200 ft; sorties no longer than 3000 m.', 3000.0, 200 * 0.3048),
    ('Visit every house at 70 m. The battery lasts 20 minutes at 10 m/s.', 12000.0, 70.0),
    ('Visit every house at 70 m; the battery lasts 0.5 h at 36 km/h; each flight at most 9 km.',
     9000.0, 70.0),
])
def test_a_flight_limit_is_a_length_never_an_altitude(text, limit_m, altitude_m):
    spec = parse_instruction(text)
    assert spec.max_flight_m == pytest.approx(limit_m)
    assert spec.altitude_m == pytest.approx(altitude_m)
    assert not spec.ignored
    assert any(r.startswith('flight limit') for r in spec.recognised)


def test_no_flight_limit_unless_asked():
    assert parse_instruction('Fly around each building at 100 m, return home.').max_flight_m == 0


def test_flight_limit_errors():
    with pytest.raises(PerceptionError) as info:
        parse_instruction('Visit every house at 70 m. The battery lasts 20 minutes.')
    assert info.value.code == PerceptionCode.INSTRUCTION_NOT_UNDERSTOOD
    assert 'cruise speed' in info.value.message
    with pytest.raises(PerceptionError) as info:
        parse_instruction('Visit every house, each flight at most 5 km, flights of at most 7 km.')
    assert info.value.code == PerceptionCode.CONTRADICTORY_INSTRUCTION
    with pytest.raises(PerceptionError) as info:
        parse_instruction('Visit every house, each flight at most 0 km.')
    assert info.value.code == PerceptionCode.INVALID_INPUT
