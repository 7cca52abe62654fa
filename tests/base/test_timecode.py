"""Drop-frame timecode: the labels the camera and the Vicon system share."""

from fractions import Fraction

import pytest

from corpus_tools.errors import CorpusError
from corpus_tools.timecode import (
    FRAMES_PER_DAY,
    audio_samples_for_frames,
    format_timecode,
    frame_to_seconds,
    parse_timecode,
)


def test_minute_boundary_skips_two_labels():
    assert format_timecode(parse_timecode("00:00:59;29") + 1) == "00:01:00;02"


def test_tenth_minute_does_not_skip():
    assert parse_timecode("00:10:00;00") == 17982
    assert format_timecode(parse_timecode("00:09:59;29") + 1) == "00:10:00;00"


def test_hour_has_107892_frames():
    assert parse_timecode("01:00:00;00") == 107892


def test_round_trip_every_frame_of_the_first_hour_and_across_midnight():
    for frame in range(0, 107892 + 5000):
        assert parse_timecode(format_timecode(frame)) == frame
    assert format_timecode(FRAMES_PER_DAY) == "00:00:00;00"
    assert format_timecode(FRAMES_PER_DAY - 1) == "23:59:59;29"


def test_labels_keep_pace_with_the_wall_clock():
    # one hour of labels is 3600 s of real time to within one frame (3.6 s error if
    # counted at 30 fps, which is why drop-frame exists)
    assert abs(frame_to_seconds(parse_timecode("01:00:00;00")) - 3600.0) < 0.004


@pytest.mark.parametrize(
    "label, words",
    [
        ("00:01:00;00", "does not exist"),
        ("00:01:00;01", "does not exist"),
        ("00:00:00:00", "malformed"),
        ("1:00:00;00", "malformed"),
        ("00:60:00;00", "out of range"),
        ("00:00:00;30", "out of range"),
    ],
)
def test_bad_labels_are_refused(label, words):
    with pytest.raises(CorpusError, match=words):
        parse_timecode(label, where="cuts.tsv: line 3")


def test_error_names_the_place():
    with pytest.raises(CorpusError, match=r"^cuts.tsv: line 3: malformed"):
        parse_timecode("junk", where="cuts.tsv: line 3")


def test_audio_samples_follow_8008_per_5_frames():
    assert audio_samples_for_frames(5) == 8008
    assert audio_samples_for_frames(1000) == 1601600
    for n in range(1, 200):
        exact = Fraction(n * 8008, 5)
        assert abs(audio_samples_for_frames(n) - exact) <= Fraction(1, 2)
