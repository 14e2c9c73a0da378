"""swarm_env.arguments: the argparse types behind the benchmarks' one-line input errors."""

from __future__ import annotations

import argparse

import pytest

from swarm_env.arguments import integer, integers, number


def test_values_in_range_parse_and_the_rest_say_what_is_allowed():
    assert integer(1)("3") == 3 and integer(1, 255)("255") == 255 and integers(1)("1, 2,") == [1, 2]
    assert number(above=0)("0.5") == 0.5 and number(minimum=0, maximum=1)("1") == 1.0 and number()("-3") == -3.0
    cases = [
        (integer(1), "0", "got '0'; allowed: an integer >= 1"),
        (integer(0, note="random seeds are non-negative"), "-1",
         "got '-1'; allowed: an integer >= 0 (random seeds are non-negative)"),
        (integer(1, 255), "1.5", "got '1.5'; allowed: an integer in [1, 255]"),
        (integers(1), "", "got ''; allowed: comma-separated integers >= 1"),
        (number(above=0, unit="s"), "inf", "got 'inf'; allowed: a finite number > 0 (s)"),
        (number(minimum=0, maximum=1), "nan", "got 'nan'; allowed: a finite number >= 0 and <= 1"),
        (number(unit="dB"), "loud", "got 'loud'; allowed: a finite number (dB)"),
    ]
    for parse, text, message in cases:
        with pytest.raises(argparse.ArgumentTypeError) as exc:
            parse(text)
        assert str(exc.value) == message


def test_argparse_names_the_flag_and_exits_2(capsys):
    parser = argparse.ArgumentParser(prog="prog")
    parser.add_argument("--repeats", type=integer(1), default=20)
    assert parser.parse_args([]).repeats == 20
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["--repeats", "0"])
    assert exc.value.code == 2
    last = capsys.readouterr().err.splitlines()[-1]
    assert last == "prog: error: argument --repeats: got '0'; allowed: an integer >= 1"
