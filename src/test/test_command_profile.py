"""Command profiles (sma_core.command_profile): the t,u CSV the discovery writes, and the built-ins."""

import numpy as np
import pytest

from sma_core.command_profile import ProfileError, built_in, load_profile, read_profile_csv


def test_a_csv_profile_holds_each_command_until_the_next_time(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("note,t,u\nstart,0,1.5\n,0.5,-4\n,2.0,0\n")
    p = read_profile_csv(path)
    assert p.duration == 2.0 and p.source == str(path)
    assert [p(t) for t in (-1.0, 0.0, 0.49, 0.5, 1.99, 2.0, 50.0)] == [1.5, 1.5, 1.5, -4.0, -4.0,
                                                                      0.0, 0.0]
    assert load_profile(str(path), 5.0).duration == 5.0


@pytest.mark.parametrize("text, where", [
    ("t,x\n0,1\n", "line 1: no column u"),
    ("t,u\n0,1\n0.5,abc\n", "line 3, column u: not a number"),
    ("t,u\n0,1\n0.5,4.5\n", "line 3, column u: 4.5 is outside the drive range"),
    ("t,u\n0,1\n0.5,1\n0.5,2\n", "line 4, column t: 0.5 s does not come after 0.5 s"),
    ("t,u\n-1,1\n", "line 2, column t: the first time is -1 s"),
    ("t,u\n0,nan\n", "line 2, column u"),
    ("t,u\n", "no rows after the header"),
])
def test_a_bad_csv_profile_names_its_file_line_and_column(tmp_path, text, where):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ProfileError) as err:
        read_profile_csv(path)
    assert str(path) in str(err.value) and where in str(err.value)


def test_the_built_in_profiles():
    steps = built_in("random_steps", 30.0, seed=3, amplitude=4.0)
    u = np.array([steps(t) for t in np.arange(0, 30, 0.01)])
    assert np.abs(u).max() <= 4.0 and 2 <= np.unique(u).size < 60
    sine = built_in("sine", 10.0, amplitude=2.0, frequency=0.5, offset=0.5)
    assert sine(0.5) == pytest.approx(0.5 + 2.0 * np.sin(np.pi * 0.5), abs=1e-9)
    with pytest.raises(ProfileError, match="no built-in profile"):
        load_profile("ramp", 10.0)
    with pytest.raises(ProfileError, match="duration must be > 0"):
        built_in("sine", 0.0)
