"""`ucm_bringup.progress.RunProgress`: one display for every mode, a tqdm bar on a terminal
and occasional plain lines elsewhere, with percent, sim time, rate and ETA."""

import io
import re
import time

import pytest

from ucm_bringup.progress import PLAIN_INTERVAL, RunProgress

LINE = re.compile(
    r'\[ucm\] t = (?P<t>[0-9.e+-]+) / 25 s \((?P<pct>[0-9.]+) %\), tick (?P<tick>\d+), '
    r'(?P<rate>[0-9.e+?-]+) ticks/s, \d+:\d\d elapsed, ETA (?P<eta>[0-9:?]+)'
)


def test_plain_lines_the_first_update_then_one_per_interval_and_the_end():
    out = io.StringIO()
    p = RunProgress(25.0, total_ticks=2500, stream=out, bar=False, interval=3600.0)
    for k in range(0, 2501, 50):
        p.update(0.01 * k, tick=k)
    p.close()
    p.update(30.0, tick=3000)  # after close: nothing
    lines = out.getvalue().splitlines()
    assert len(lines) == 2, lines
    first, last = (LINE.match(line) for line in lines)
    assert first['tick'] == '0' and first['pct'] == '0.0' and first['eta'] == '?'
    assert last['tick'] == '2500' and last['t'] == '25' and last['pct'] == '100.0'
    assert last['eta'] == '0:00'


def test_plain_rate_and_eta_follow_the_mean_rate_since_the_first_update():
    out = io.StringIO()
    p = RunProgress(25.0, total_ticks=2500, stream=out, bar=False, interval=0.0)
    p.update(0.0, tick=0)
    time.sleep(0.2)
    p.update(5.0, tick=500)
    found = LINE.match(out.getvalue().splitlines()[-1])
    rate = float(found['rate'])
    assert 0 < rate <= 500 / 0.2  # at most the ticks over the time slept
    minutes, seconds = map(int, found['eta'].split(':'))
    assert abs(60 * minutes + seconds - 2000 / rate) <= 0.5 + 1e-9  # rounded to a second


def test_embedded_runs_count_sim_seconds_and_carry_a_note():
    out = io.StringIO()
    p = RunProgress(500.0, stream=out, bar=False, interval=0.0)
    p.update(0.0, note='step 1.00e-03 s')
    time.sleep(0.05)
    p.update(10.0, note='step 2.00e-03 s')
    line = out.getvalue().splitlines()[-1]
    assert re.fullmatch(
        r'\[ucm\] t = 10 / 500 s \(2\.0 %\), [0-9.]+ sim-s/s, 0:00 elapsed, ETA \d+:\d\d, '
        r'step 2\.00e-03 s',
        line,
    ), line


def test_the_bar_redraws_in_place_and_lines_go_above_it():
    out = io.StringIO()
    p = RunProgress(25.0, total_ticks=2500, stream=out, bar=True)
    p.update(2.5, tick=250)
    print('[plant] a line of a node', file=p.stream, flush=True)
    p.write('[ucm] warning: something')
    p.update(25.0, tick=2500)
    p.close()
    text = out.getvalue()
    assert '\r[ucm]  10%|' in text and 't =  2.5 / 25 s, tick 250' in text
    assert '[plant] a line of a node\n' in text and '[ucm] warning: something\n' in text
    assert text.endswith('\n') and 't =   25 / 25 s, tick 2500' in text.rsplit('\r', 2)[-1]
    assert 'ticks/s]' in text


def test_a_total_that_is_not_positive_is_refused():
    with pytest.raises(ValueError, match='`total`'):
        RunProgress(0.0)


def test_the_plain_interval_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv('UCM_PROGRESS_INTERVAL', '2.5')
    assert RunProgress(1.0, bar=False).interval == 2.5
    monkeypatch.delenv('UCM_PROGRESS_INTERVAL')
    assert RunProgress(1.0, bar=False).interval == PLAIN_INTERVAL == 5.0
    monkeypatch.setenv('UCM_PROGRESS_INTERVAL', 'soon')
    with pytest.raises(ValueError, match='`UCM_PROGRESS_INTERVAL`'):
        RunProgress(1.0, bar=False)


@pytest.mark.parametrize('ticks', [None, 2000])
def test_a_run_whose_first_report_is_its_end_shows_a_rate(ticks):
    """A compiled embedded run reports once per segment: one update at the end. Its rate is
    the mean since the display started, on the plain line and on the bar alike."""
    unit = 'sim-s/s' if ticks is None else 'ticks/s'
    for bar in (False, True):
        out = io.StringIO()
        p = RunProgress(200.0, total_ticks=ticks, stream=out, bar=bar, interval=3600.0)
        time.sleep(0.01)  # some wall time passes before the report (never waited on)
        p.update(200.0, tick=ticks)
        p.close()
        text = out.getvalue().rsplit('\r', 1)[-1]
        found = re.search(rf'([0-9.e+]+|\?) {unit}', text)
        assert found and found[1] != '?', text
        assert float(found[1]) <= (200.0 if ticks is None else ticks) / 0.01
