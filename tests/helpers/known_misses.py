"""Parametrised cases with a list of known misses: each listed case is a strict xfail carrying
its cause, so a miss that starts passing fails the run and must come off the list."""
from typing import Any, Dict, Hashable

import pytest


def case(key: Hashable, values: tuple, misses: Dict[Any, str], case_id: str):
    """``pytest.param(*values)`` with id ``case_id``, a strict xfail with its reason when
    ``key`` is in ``misses``."""
    reason = misses.get(key)
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(*values, marks=marks, id=case_id)
