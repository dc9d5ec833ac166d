"""Tests of the grip models' construction and validation (:mod:`reactionless.reaction`).

The physics of the grips (eq. 24 with worked numbers, the limits' loads) is
in ``test_reference.py``; here: what the constructors accept and refuse, with
the message naming the field, and that settings reach the model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from reactionless.errors import ConfigError
from reactionless.reaction import GripLimits, RigidGrip, SpringDamperGrip, make_grip


@pytest.mark.parametrize("field", ["kp", "kc"])
@pytest.mark.parametrize("bad", [-1.0, -1e-12, math.nan, math.inf, -math.inf, [1.0, 2.0, -3.0], [1.0, math.nan, 0.0]])
def test_spring_refuses_negative_or_non_finite_gains_naming_the_field(field, bad):
    """A gain below 0 or not finite (alone or as one of the three) is refused, naming ``grip.kp``/``grip.kc``."""
    with pytest.raises(ConfigError, match=rf"^grip\.{field}: expected a number >= 0 or 3 of them \(x, y, theta\), got "):
        SpringDamperGrip(**{field: bad})


@pytest.mark.parametrize("field", ["kp", "kc"])
def test_spring_accepts_zero_and_stores_three_floats(field):
    """0 is a valid gain (no spring, or no damper); gains are stored as 3 float64 per world component.

    Integer input is converted: the force must not be computed in integer
    arithmetic (``kp = 3`` and an anchor offset of 0.5 give 1.5 N, not 1).
    """
    grip = SpringDamperGrip(**{field: 0})
    np.testing.assert_array_equal(getattr(grip, field), [0.0, 0.0, 0.0])
    ints = SpringDamperGrip(kp=3, kc=[1, 2, 4])
    assert ints.kp.dtype == np.float64 and ints.kc.dtype == np.float64
    np.testing.assert_array_equal(ints.kp, [3.0, 3.0, 3.0])
    np.testing.assert_array_equal(ints.kc, [1.0, 2.0, 4.0])
    f = ints.force(np.array([0.5, 0.0, 0.0]), np.zeros(3), np.zeros(3))
    assert f[0] == -1.5


@pytest.mark.parametrize("bad", [[1.0, 2.0], [[1.0, 2.0, 3.0]] * 2, "stiff", None])
def test_spring_gains_must_be_one_or_three_numbers(bad):
    """Two gains, a matrix, a word or nothing are refused with the same message (not numpy's error)."""
    with pytest.raises(ConfigError, match=r"^grip\.kc: expected a number >= 0 or 3 of them"):
        SpringDamperGrip(kc=bad)


@pytest.mark.parametrize("field", ["tangential", "pull_out", "moment"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, True, False, "1", None, [1.0]])
def test_grip_limits_refuse_non_positive_or_non_numbers_naming_the_field(field, bad):
    """A limit must be a number > 0 or inf; 0, negatives, NaN, booleans and non-numbers are refused by name."""
    with pytest.raises(ConfigError, match=rf"^grip\.limits\.{field}: expected a number > 0 \(or inf\), got "):
        GripLimits(**{field: bad})


def test_grip_limits_store_floats_and_say_whether_limited():
    """Integer limits become floats; ``limited`` is True as soon as one limit is finite."""
    lim = GripLimits(tangential=2)
    assert type(lim.tangential) is float and lim.tangential == 2.0
    assert lim.limited and not GripLimits().limited
    for field in ("tangential", "pull_out", "moment"):
        assert GripLimits(**{field: 1e9}).limited


def test_make_grip_by_name_passes_the_spring_settings():
    """``make_grip`` builds the named model; the spring gets exactly the gains given, defaults otherwise."""
    assert make_grip("rigid") == RigidGrip()
    assert make_grip("rigid", kp=1.0) == RigidGrip()
    g = make_grip("spring", kp=[1.0, 2.0, 3.0], kc=7.0)
    assert isinstance(g, SpringDamperGrip)
    np.testing.assert_array_equal(g.kp, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(g.kc, [7.0, 7.0, 7.0])
    d = make_grip("spring")
    np.testing.assert_array_equal(d.kp, [3000.0] * 3)  # the paper's k_p = k_c = 3000 (eq. 24)
    np.testing.assert_array_equal(d.kc, [3000.0] * 3)


def test_make_grip_unknown_name():
    """An unknown model is refused with the name and the choices."""
    with pytest.raises(ConfigError, match=r"^grip: unknown grip model 'glue' \(use 'rigid' or 'spring'\)$"):
        make_grip("glue")
