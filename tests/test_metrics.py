"""The official SPEED+ score on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from paidvit import metrics
from paidvit.constants import ROTATION_ERROR_THRESHOLD_DEG, TRANSLATION_ERROR_THRESHOLD

Q_ID = [1.0, 0.0, 0.0, 0.0]


def q_about_z(angle_rad: float) -> list[float]:
    return [math.cos(angle_rad / 2), 0.0, 0.0, math.sin(angle_rad / 2)]


def test_hand_computed_case():
    # 10 m away, 0.3 m off: e_t = 0.03; 10° about z: e_q = 10° in rad.
    s = metrics.speed_score(q_about_z(math.radians(10)), [0.3, 0, 10], Q_ID, [0, 0, 10], True)
    assert s.e_t[0] == pytest.approx(0.03)
    assert s.e_q[0] == pytest.approx(math.radians(10))
    assert s.score[0] == pytest.approx(0.03 + math.radians(10))
    assert s.E_t_m[0] == pytest.approx(0.3)
    assert s.E_R_deg[0] == pytest.approx(10.0)


def test_quaternion_sign_invariance():
    q = np.array(q_about_z(0.7))
    a = metrics.rotation_error_rad(q, Q_ID)
    b = metrics.rotation_error_rad(-q, Q_ID)
    np.testing.assert_allclose(a, b)
    np.testing.assert_allclose(a, 0.7)


@pytest.mark.parametrize("factor, zeroed", [(0.999, True), (1.001, False)])
def test_translation_threshold_just_below_and_above(factor, zeroed):
    dx = TRANSLATION_ERROR_THRESHOLD * factor * 5.0
    e_on = metrics.relative_translation_error([dx, 0, 5.0], [0, 0, 5.0], apply_threshold=True)[0]
    e_off = metrics.relative_translation_error([dx, 0, 5.0], [0, 0, 5.0], apply_threshold=False)[0]
    assert e_off == pytest.approx(TRANSLATION_ERROR_THRESHOLD * factor)
    assert bool(e_on == 0.0) == zeroed
    if not zeroed:
        assert e_on == e_off


@pytest.mark.parametrize("factor, zeroed", [(0.999, True), (1.001, False)])
def test_rotation_threshold_just_below_and_above(factor, zeroed):
    angle = math.radians(ROTATION_ERROR_THRESHOLD_DEG * factor)
    e_on = metrics.official_rotation_error(q_about_z(angle), Q_ID, apply_threshold=True)[0]
    e_off = metrics.official_rotation_error(q_about_z(angle), Q_ID, apply_threshold=False)[0]
    assert e_off == pytest.approx(angle, rel=1e-6)
    assert bool(e_on == 0.0) == zeroed


def test_thresholds_are_the_official_values():
    assert TRANSLATION_ERROR_THRESHOLD == 2.173e-3
    assert ROTATION_ERROR_THRESHOLD_DEG == 0.169
    assert metrics.ROTATION_ERROR_THRESHOLD_RAD == pytest.approx(0.169 * math.pi / 180)


def test_domain_score_is_the_mean_and_reports_medians():
    q_pred = [q_about_z(math.radians(a)) for a in (0.0, 10.0, 20.0)]
    t_pred = [[0, 0, 10], [0.1, 0, 10], [0.5, 0, 10]]
    s = metrics.domain_score(q_pred, t_pred, [Q_ID] * 3, [[0, 0, 10]] * 3, apply_thresholds=True)
    assert s["count"] == 3
    assert s["E_R_deg_mean"] == pytest.approx(10.0)
    assert s["E_t_m_median"] == pytest.approx(0.1)
    expected = np.mean([0.0, 0.01 + math.radians(10), 0.05 + math.radians(20)])
    assert s["score_mean"] == pytest.approx(expected)


def test_shape_errors_are_reported():
    with pytest.raises(ValueError, match="q_pred"):
        metrics.rotation_error_rad([[1, 0, 0]], [Q_ID])
