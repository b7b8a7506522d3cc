"""Hypothesis profiles for the property tests.

``ci`` (the default): no deadline (shared 2-core CI machines make timings noisy),
derandomised so every run checks the same examples, and no example database written into the
checkout. ``dev``: random examples, more of them, with the local database. Choose with
``HYPOTHESIS_PROFILE=dev``.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile(
    'ci', deadline=None, max_examples=60, derandomize=True, database=None, print_blob=True
)
settings.register_profile('dev', deadline=None, max_examples=300)
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'ci'))
