"""The one check of a resumed run folder: the same settings pass, other settings are one line naming them."""

from __future__ import annotations

import pytest

from grammargrasp.errors import InputError
from grammargrasp.runfolder import check_same_settings

FIX = "resume with the same settings, or choose another --out"


def test_the_same_settings_pass_as_json_stores_them():
    stored = {"target": "t.h5:0", "seed": 0, "environment": [50.0, 20.0, 0.0, 9.81], "config": {"parts": 4}}
    requested = {"target": "t.h5:0", "seed": 0, "environment": (50.0, 20.0, 0.0, 9.81), "config": {"parts": 4}}
    check_same_settings(stored, requested, "runs/x", "a run", FIX)  # a tuple is stored as a list


def test_other_settings_name_each_key_with_its_stored_and_requested_value_and_the_fix():
    stored = {"target": "t.h5:2000", "seed": 0, "space": "latent", "budget": 20}
    requested = {"target": "t.h5:7", "seed": 3, "space": "latent", "budget": 20, "fingertip": "flat"}
    with pytest.raises(InputError) as err:
        check_same_settings(stored, requested, "runs/x", "a run", FIX)
    msg = str(err.value)
    assert "runs/x holds a run with other settings (fingertip, seed, target)" in msg
    assert 'stored seed=0, target="t.h5:2000", fingertip=(absent);' in msg
    assert 'requested seed=3, target="t.h5:7", fingertip="flat".' in msg
    assert msg.endswith(FIX) and "\n" not in msg and "budget" not in msg


def test_nested_settings_are_compared_key_by_key_and_long_lists_are_cut():
    stored = {"config": {"parts": 4, "grid": 16}, "seed": 0}
    requested = {"config": {"parts": 5, "grid": 16}, "seed": 0, **{f"k{i}": i for i in range(5)}}
    with pytest.raises(InputError) as err:
        check_same_settings(stored, requested, "t.h5.partial", "an interrupted run", FIX)
    msg = str(err.value)
    assert "(config.parts, k0, k1, k2, k3, k4)" in msg and "config.parts=4" in msg and "config.parts=5" in msg
    assert "and 2 more" in msg and "k3=" not in msg  # every key named, the first few spelt out, changed first


def test_unreadable_settings_are_refused_with_the_fix():
    with pytest.raises(InputError, match=f"runs/x holds a run whose settings cannot be read: {FIX}"):
        check_same_settings(None, {"seed": 0}, "runs/x", "a run", FIX)
