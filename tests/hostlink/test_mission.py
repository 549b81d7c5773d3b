"""Mission files: shipped missions parse; bad files fail with file and line before anything moves."""

import math

import pytest

from hostlink.mission import MissionError, load_mission, parse_mission, shipped_missions

PAPER_POINTS_MM = [
    (163.9, 17.22, 211.0), (210.0, 50.0, 150.0), (185.4, 82.5, 122.8), (240.0, 165.0, 73.0),
    (120.0, 90.0, 210.0), (80.0, 40.0, 250.0), (140.0, 110.0, 160.0),
]


def test_shipped_missions_parse() -> None:
    assert {"paper7", "pick_place", "line_circle"} <= set(shipped_missions())
    for name in shipped_missions():
        assert load_mission(name).actions


def test_paper7_measures_the_papers_points_in_order() -> None:
    mission = load_mission("paper7")
    assert [a.target_mm for a in mission.measured] == PAPER_POINTS_MM
    assert [a.label for a in mission.measured] == [f"P{i}" for i in range(1, 8)]
    assert mission.actions[0].kind == "home"


def test_line_is_split_into_linear_segments_from_previous_point() -> None:
    m = parse_mission("[[step]]\nmove = [200, 0, 100]\n[[step]]\nline = { to = [100, 100, 100], segments = 4 }\n")
    segs = m.actions[1:]
    assert len(segs) == 4 and all(a.linear for a in segs)
    assert segs[1].target_mm == pytest.approx((150.0, 50.0, 100.0))
    assert segs[-1].target_mm == (100.0, 100.0, 100.0)


def test_circle_points_lie_on_the_circle() -> None:
    m = parse_mission("[[step]]\ncircle = { center = [180, 80, 150], radius_mm = 30, points = 6 }\n")
    for a in m.actions:
        x, y, z = a.target_mm
        assert math.hypot(x - 180, y - 80) == pytest.approx(30.0)
        assert z == 150


def test_pick_place_expands_to_six_moves_measuring_pick_and_place() -> None:
    m = parse_mission("[[step]]\npick_place = { pick = [200, 40, 120], place = [150, 150, 120], approach_mm = 40 }\n")
    assert len(m.actions) == 6
    assert [a.target_mm[2] for a in m.actions] == [160, 120, 160, 160, 120, 160]
    assert [a.measure for a in m.actions] == [False, True, False, False, True, False]


def test_defaults_and_step_options() -> None:
    m = parse_mission("[defaults]\nspeed_pct = 30\n[[step]]\nmove = [1, 2, 3]\n[[step]]\nmove = [1, 2, 3]\nspeed_pct = 90\n")
    assert [a.options.speed_pct for a in m.actions] == [30, 90]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("name = 'x'\n\n[[step]]\nmove = [1, 2]\n", "m.toml:3: step 1: move: expected 3 numbers"),
        ("[[step]]\nmove = [1, 2, 3]\n[[step]]\njoints = [1, 2, 3, 'a']\n", "m.toml:3: step 2: joints"),
        ("[[step]]\nmove = [1, 2, 3]\nfly = true\n", "unknown key(s) fly"),
        ("[[step]]\nmove = [1, 2, 3]\nhome = true\n", "one step does one thing"),
        ("[[step]]\nline = { to = [1, 2, 3] }\n", "no start point"),
        ("[[step]]\nmove = [1, 2, 3]\nspeed_pct = 0\n", "speed_pct = 0"),
        ("[[step]]\nmove = [1, 2, nan]\n", "finite number"),
        ("[[step]]\ncircle = { center = [1, 2, 3], radius_mm = -1 }\n", "radius_mm"),
        ("name = 'x'\n", "no [[step]]"),
        ("[[step]\n", "m.toml: "),
        ("[[step]]\nlabel = 'wait'\n", "nothing to do"),
    ],
)
def test_bad_missions_name_file_and_line(text: str, expected: str) -> None:
    with pytest.raises(MissionError) as info:
        parse_mission(text, "m.toml")
    assert expected in str(info.value)


def test_unknown_mission_name() -> None:
    with pytest.raises(MissionError, match="unknown mission 'nope'"):
        load_mission("nope")


def test_trim_option() -> None:
    m = parse_mission("[defaults]\ntrim = true\n[[step]]\nmove = [1, 2, 3]\n[[step]]\nmove = [1, 2, 3]\ntrim = false\n")
    assert [a.options.trim for a in m.actions] == [True, False]
    assert parse_mission("[[step]]\nmove = [1, 2, 3]\n").actions[0].options.trim is False
    with pytest.raises(MissionError, match="m.toml:3: trim: expected true or false"):
        parse_mission("\n\n[[step]]\nmove = [1, 2, 3]\ntrim = 1\n", "m.toml")
