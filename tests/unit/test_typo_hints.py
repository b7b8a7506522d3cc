"""A mistyped scenario name, field or option is refused in one line that names the closest
match (difflib), before anything runs."""

from __future__ import annotations

import pytest

from ucm_bringup import cli


@pytest.mark.parametrize(
    ('argv', 'hint'),
    [
        (['run', 'ex1_homogenous'], '(did you mean ex1_homogeneous?)'),
        (
            ['run', 'ex1_homogeneous', '--set', 'control.hstar=120'],
            '(did you mean control.h_star?)',
        ),
        (
            ['run', 'ex1_homogeneous', '--control_period', '0.01'],
            '(did you mean --control-period?)',
        ),
        (['show', 'gyro_ex1_sine_chian'], '(did you mean gyro_ex1_sine_chain?)'),
    ],
)
def test_a_typo_names_the_closest_match(argv, hint, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        code = cli.main(argv)
        raise SystemExit(code)
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('ucm: error:'), lines
    assert lines[0].endswith(hint) or hint in lines[0], lines[0]
    assert not any(tmp_path.iterdir())  # nothing written


def test_a_word_close_to_nothing_gets_no_hint(capsys):
    with pytest.raises(SystemExit) as exit_:
        raise SystemExit(cli.main(['run', 'zzzzqqqq']))
    assert exit_.value.code == 2
    assert 'did you mean' not in capsys.readouterr().err


@pytest.mark.parametrize(
    ('argv', 'hint'),
    [
        # `--out` is an option of `ucm run`, not of `ucm analyze`: never "did you mean --out?"
        (['analyze', 'RUN.mcap', '--out', 'x'], None),
        (['analyze', 'RUN.mcap', '--plotz', 'x'], '(did you mean --plots?)'),
        (['run', 'ex1_homogeneous', '--durration', '3'], '(did you mean --duration?)'),
        (['run', 'ex1_homogeneous', '--bogus'], None),
    ],
)
def test_an_option_hint_names_an_option_of_the_command_given(argv, hint, capsys):
    with pytest.raises(SystemExit) as exit_:
        raise SystemExit(cli.main(argv))
    assert exit_.value.code == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith('ucm: error: unrecognized arguments:'), line
    if hint is None:
        assert 'did you mean' not in line, line
    else:
        assert line.endswith(hint), line
