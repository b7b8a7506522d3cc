"""``ucm reproduce``'s report.html in a real browser (headless Chromium, Debian's
``chromium``): no console or page errors, every image loads (naturalWidth > 0), the table
has every row, and a screenshot renders.

The check runs in the page: a copy of the report gets a script first in its <head> that
collects errors and, on load, writes what it found into a <pre id="ucm-check"> that
``chromium --headless --dump-dom`` prints. Chromium is installed with apt-get where it is
missing and this runs as root; elsewhere the test is skipped, saying why.
"""

import json
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys

import pytest

from ucm_bringup.reproduce.table import EXAMPLES, ROWS

REPO = Path(__file__).resolve().parents[2]
CHECK = """<script>
window.ucmErrors = [];
window.addEventListener('error', function (e) {
  var what = e.message || ('could not load ' + (e.target && (e.target.src || e.target.href)));
  window.ucmErrors.push(String(what).slice(0, 200));
}, true);
var consoleError = console.error;
console.error = function () {
  window.ucmErrors.push(Array.prototype.join.call(arguments, ' '));
  consoleError.apply(console, arguments);
};
window.addEventListener('load', function () {
  var images = Array.prototype.slice.call(document.images);
  var broken = images.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  var out = document.createElement('pre');
  out.id = 'ucm-check';
  out.textContent = JSON.stringify({
    images: images.length,
    broken: broken.map(function (i) { return i.alt; }),
    rows: document.querySelectorAll('table.rows tbody tr').length,
    errors: window.ucmErrors,
  });
  document.body.appendChild(out);
});
</script>"""


def _chromium() -> str | None:
    return shutil.which('chromium') or shutil.which('chromium-browser')


@pytest.fixture(scope='module')
def chromium() -> str:
    found = _chromium()
    if found is None and shutil.which('apt-get') and os.geteuid() == 0:
        # a fresh machine may have no package lists yet: fetch them if the first try fails
        for command in (['install'], ['update'], ['install']):
            args = ['-y', '-q', 'chromium'] if command == ['install'] else ['-q']
            subprocess.run(['apt-get', *command, *args], capture_output=True, timeout=900,
                           check=False)  # fmt: skip
            found = _chromium()
            if found is not None:
                break
    if found is None:
        pytest.skip('no chromium, and it cannot be installed here (apt-get as root)')
    return found


def browse(chromium: str, *args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    flags = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage',
             '--no-first-run', '--enable-logging=stderr', '--v=0']  # fmt: skip
    return subprocess.run([chromium, *flags, *args], capture_output=True, text=True,
                          timeout=timeout, check=False)  # fmt: skip


@pytest.fixture(scope='module')
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('report') / 'lattice'
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1')
    proc = subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', 'reproduce', '--quick', '--only', 'lattice',
         '--out', str(out), '--workers', '2'],
        capture_output=True, text=True, timeout=900, env=env, cwd=REPO, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out / 'report.html'


@pytest.mark.slow
def test_report_loads_in_chromium_with_every_image_and_row(chromium, report, tmp_path):
    probe = tmp_path / 'probe.html'
    probe.write_text(report.read_text().replace('<head>', '<head>' + CHECK, 1))
    proc = browse(chromium, '--virtual-time-budget=20000', '--dump-dom', probe.as_uri())
    found = re.search(r'<pre id="ucm-check">(.*?)</pre>', proc.stdout, re.S)
    assert found, f'the page did not finish loading: {proc.stderr[-2000:]}'
    result = json.loads(found.group(1).replace('&quot;', '"').replace('&amp;', '&'))
    lattice = {e.name for e in EXAMPLES if e.group == 'lattice'}
    assert result['rows'] == sum(r.example in lattice for r in ROWS)
    assert result['images'] == report.read_text().count('<img ') > 0
    assert result['broken'] == []
    assert result['errors'] == []
    console = [line for line in proc.stderr.splitlines() if 'CONSOLE' in line]
    assert console == [], console


@pytest.mark.slow
def test_report_renders_a_screenshot(chromium, report, tmp_path):
    shot = tmp_path / 'report.png'
    proc = browse(chromium, f'--screenshot={shot}', '--window-size=1400,1800',
                  '--hide-scrollbars', report.as_uri())  # fmt: skip
    assert shot.is_file(), proc.stderr[-2000:]
    assert shot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and shot.stat().st_size > 20_000
