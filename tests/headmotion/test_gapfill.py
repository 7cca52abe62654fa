"""Tests for corpus_tools.gapfill: gap detection, the filling rules, fill accuracy."""

from __future__ import annotations

import numpy as np

from corpus_tools.headmotion.gapfill import fill_gaps, find_gaps, max_gap_frames

PERIOD_S = 1001 / 120000


def test_max_gap_frames_uses_the_genlocked_period() -> None:
    assert max_gap_frames(0.1, PERIOD_S) == 11  # 12 frames would last 100.1 ms
    assert max_gap_frames(12 * PERIOD_S, PERIOD_S) == 12
    assert max_gap_frames(0.0, PERIOD_S) == 0


def test_find_gaps_matches_a_plain_scan() -> None:
    rng = np.random.default_rng(0)
    missing = rng.random((300, 7)) < 0.3
    missing[:5, 0] = True
    missing[-4:, 6] = True
    expected = []
    for m in range(7):
        f = 0
        while f < 300:
            if missing[f, m]:
                g = f
                while g < 300 and missing[g, m]:
                    g += 1
                expected.append((m, f, g))
                f = g
            else:
                f += 1
    got = list(zip(*(a.tolist() for a in find_gaps(missing)), strict=True))
    assert got == expected


def _signal(n: int, freqs=(1.3, 2.9), amp=3.0, seed=1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * PERIOD_S
    out = np.zeros((n, 3))
    for f in freqs:
        out += rng.normal(0, amp, 3) * np.sin(
            2 * np.pi * f * t[:, None] + rng.uniform(0, 6, 3)
        )
    return out


def test_quadratic_motion_is_filled_exactly() -> None:
    k = np.arange(200, dtype=np.float64)
    truth = np.c_[0.02 * k**2, -0.5 * k + 3, 0.001 * (k - 50) ** 2][:, None, :]
    pts = truth.copy()
    pts[80:91, 0] = np.nan
    out, filled = fill_gaps(pts, 11)
    assert filled[80:91, 0].all() and filled.sum() == 11
    np.testing.assert_allclose(out[80:91], truth[80:91], atol=1e-4)
    np.testing.assert_array_equal(out[~filled], pts[~filled])  # observed samples untouched


def test_noisy_speech_rate_motion_beats_linear_interpolation() -> None:
    rng = np.random.default_rng(2)
    spline_err, linear_err = [], []
    for seed in range(20):
        truth = _signal(400, freqs=(1.3, 2.9, 4.7), amp=2.0, seed=seed)[:, None, :]
        pts = truth + rng.normal(0, 0.2, truth.shape)
        pts[150:161] = np.nan
        out, _ = fill_gaps(pts, 11)
        spline_err.append(np.linalg.norm(out[150:161] - truth[150:161], axis=-1))
        a, b = pts[149], pts[161]
        lin = a + (b - a) * (np.arange(1, 12) / 12)[:, None, None]
        linear_err.append(np.linalg.norm(lin - truth[150:161], axis=-1))
    rms_s = float(np.sqrt(np.mean(np.square(spline_err))))
    rms_l = float(np.sqrt(np.mean(np.square(linear_err))))
    print(f"11-frame gaps, 0.2 mm noise: spline RMS {rms_s:.3f} mm, linear {rms_l:.3f} mm")
    assert rms_s < 0.6 and rms_s < rms_l


def test_rules_long_edge_blocked_and_unsupported_gaps_stay_empty() -> None:
    pts = _signal(300)[:, None, :].repeat(5, axis=1)
    pts[100:112, 0] = np.nan  # 12 frames: too long for max 11
    pts[0:4, 1] = np.nan  # at the start
    pts[296:, 2] = np.nan  # at the end
    pts[50:55, 3] = np.nan  # contains a blocked frame
    pts[150:171, 4] = np.nan  # two short gaps around two lone samples (160, 161):
    pts[160:162, 4] = _signal(300)[160:162]  # too little support on either side
    pts[250:255, 4] = np.nan  # a normal short gap
    blocked = np.zeros(300, dtype=bool)
    blocked[52] = True
    out, filled = fill_gaps(pts, 11, blocked=blocked)
    assert not filled[:, :4].any()
    assert np.isnan(out[100:112, 0]).all() and np.isnan(out[50:55, 3]).all()
    assert not filled[150:171, 4].any() and filled[250:255, 4].all()
    assert filled.sum() == 5
    _, filled0 = fill_gaps(pts, 0)
    assert not filled0.any()
