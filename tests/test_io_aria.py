"""ARIA robot parameter files: the real P3-DX file and synthetic ones, good and malformed."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mpcteleop.errors import FormatError
from mpcteleop.io.aria import AriaRobot, parse_robot_params, read_robot_params
from mpcteleop.params import P3DX_FRONT_SONARS

GENERAL = """\
ConfigVersion 2.0
;SectionFlags for :
Section General settings
RobotRadius 250.00000    ; radius in mm
RobotWidth 425           ; width in mm
RobotLength 500
MaxRVelocity 180         ; absolute maximum degrees / sec
MaxVelocity 1500         ; absolute maximum mm / sec
"""

SONARS = """\
Section Sonar parameters
SonarNum 3
;  SonarUnit <sonarNumber> <x position, mm> <y position, mm> <heading of disc,
 degrees> <MTX sonar board> <MTX sonar board unit position> <MTX gain> <MTX
SonarUnit 1 100 -50 -30
SonarUnit 0 100 50 30 1 2 10 25 4335 true
SonarUnit 2 -200 0 180
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.p"
    path.write_text(text)
    return path


def test_shared_p3dx_file(shared_data: Path) -> None:
    robot = read_robot_params(shared_data / "robot" / "p3dx-sh.p")
    assert robot.sonar_units[:8] == P3DX_FRONT_SONARS
    assert len(robot.sonar_units) == 16
    assert robot.radius_m == 0.25
    assert robot.width_m == 0.425
    assert robot.length_m == 0.511
    assert robot.length_front_m == 0.21
    assert robot.length_rear_m == 0.301
    assert robot.max_speed_m_s == pytest.approx(2.2)
    assert robot.max_turn_rate_rad_s == pytest.approx(math.radians(500.0))


def test_synthetic_file_in_si(tmp_path: Path) -> None:
    robot = read_robot_params(write(tmp_path, GENERAL + SONARS))
    assert robot == AriaRobot(
        radius_m=0.25,
        width_m=0.425,
        length_m=0.5,
        length_front_m=0.25,  # absent: half the length, as in ARIA
        length_rear_m=0.25,
        max_speed_m_s=1.5,
        max_turn_rate_rad_s=math.pi,
        sonar_units=((0.1, 0.05, 30.0), (0.1, -0.05, -30.0), (-0.2, 0.0, 180.0)),
    )


def test_zero_front_length_means_half(tmp_path: Path) -> None:
    text = GENERAL + "RobotLengthFront 0\nRobotLengthRear 300\n"
    robot = read_robot_params(write(tmp_path, text))
    assert robot.length_front_m == 0.25
    assert robot.length_rear_m == 0.3
    assert robot.sonar_units == ()


def test_keywords_ignore_case_and_other_sections(tmp_path: Path) -> None:
    text = GENERAL.replace("RobotRadius", "robotradius") + (
        "Section Laser parameters\nMaxVelocity 99999\nSonarUnit 5 1 2 3\nLaserX 21\n"
    )
    robot = read_robot_params(write(tmp_path, text))
    assert robot.radius_m == 0.25
    assert robot.max_speed_m_s == 1.5  # the Laser section's MaxVelocity is not the robot's
    assert robot.sonar_units == ()


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        (GENERAL.replace("RobotWidth 425", "RobotWidth abc"), 5, "not a number"),
        (GENERAL.replace("RobotWidth 425", "RobotWidth"), 5, "one value"),
        (GENERAL.replace("RobotWidth 425", "RobotWidth 425 430"), 5, "one value"),
        (GENERAL.replace("RobotWidth 425", "RobotWidth -425"), 5, "> 0"),
        (GENERAL.replace("RobotWidth 425", "RobotWidth nan"), 5, "not finite"),
        (GENERAL + "RobotRadius 260\n", 9, "twice"),
        (GENERAL + SONARS.replace("SonarUnit 2 -200 0 180", "SonarUnit 2 -200 0"), 15, "needs"),
        (GENERAL + SONARS.replace("SonarUnit 2 -200 0 180", "SonarUnit 2 -200 x 1"), 15, "x"),
        (GENERAL + SONARS.replace("SonarUnit 2 ", "SonarUnit 1.5 "), 15, "integer"),
        (GENERAL + SONARS.replace("SonarUnit 2 ", "SonarUnit 1 "), 15, "twice"),
        (GENERAL + SONARS.replace("SonarUnit 2 ", "SonarUnit 3 "), 15, "2 is missing"),
        (GENERAL + SONARS.replace("SonarNum 3", "SonarNum 4"), 10, "SonarNum 4"),
        (GENERAL + SONARS.replace("SonarNum 3", "SonarNum three"), 10, "integer"),
    ],
)
def test_malformed_lines_name_file_and_line(
    tmp_path: Path, text: str, line: int, words: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(FormatError) as info:
        read_robot_params(path)
    assert info.value.line == line
    assert info.value.path == path
    assert words in str(info.value)
    assert f"{path}:{line}" in str(info.value)


def test_missing_required_keyword() -> None:
    text = GENERAL.replace("MaxVelocity 1500", "")
    with pytest.raises(FormatError, match="missing MaxVelocity") as info:
        parse_robot_params(text, source="mem.p")
    assert info.value.line is None
