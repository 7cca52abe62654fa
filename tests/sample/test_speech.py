"""Tests of the sample's speech synthesis and of the acoustics/clock model.

The acoustics are the sync stage's ground truth, so their timing is checked against an
independent reference: a long (256-tap) Kaiser-windowed sinc interpolation of the same
coloured source at the exact instants the clock model prescribes. The renderer's own
timing error must be far below the sync's 0.25 ms / 0.5 ppm bounds; it is held here to
0.01 samples (0.2 us) at the start, middle and end of a drifting minute.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from corpus_tools.sample import acoustics
from corpus_tools.sample.speech import CATEGORIES, synthesize_item

RATE = 48000
DURATIONS = {
    "sentence": (2.0, 4.0),
    "word": (0.5, 1.2),
    "syllable": (0.25, 0.5),
    "digit_alpha": (0.3, 0.8),
}


@pytest.mark.parametrize("category", CATEGORIES)
def test_items_have_the_category_shape(category):
    lo, hi = DURATIONS[category]
    for seed in range(6):
        item = synthesize_item(category, np.random.default_rng(seed))
        n = item.signal.shape[0]
        assert item.rate_hz == RATE
        assert lo - 1e-3 <= item.duration_s <= hi + 1e-3
        assert item.signal.dtype == item.opening.dtype == item.rounding.dtype == np.float32
        assert item.opening.shape == item.rounding.shape == (n,)
        assert abs(float(np.max(np.abs(item.signal))) - 0.5) < 1e-6
        assert item.opening[0] == item.opening[-1] == 0.0
        assert item.rounding[0] == item.rounding[-1] == 0.0
        assert item.opening.min() >= 0.0 and item.opening.max() <= 1.0
        assert item.opening.max() > 0.2  # the mouth does open
        assert item.rounding.min() >= -1.0 and item.rounding.max() <= 1.0
        # silent, closed ends (the speaker closes the mouth before and after)
        edge = round(0.02 * RATE)
        assert np.max(np.abs(item.signal[:edge])) < 0.02
        assert np.max(np.abs(item.signal[-edge:])) < 0.02


def test_same_generator_state_same_item():
    a = synthesize_item("sentence", np.random.default_rng(42))
    b = synthesize_item("sentence", np.random.default_rng(42))
    c = synthesize_item("sentence", np.random.default_rng(43))
    assert np.array_equal(a.signal, b.signal) and np.array_equal(a.opening, b.opening)
    assert a.signal.shape != c.signal.shape or not np.array_equal(a.signal, c.signal)


def test_unknown_category_is_a_programming_error():
    with pytest.raises(ValueError, match="unknown category 'poem'"):
        synthesize_item("poem", np.random.default_rng(0))


def _energy(x, width):
    return signal.oaconvolve(x.astype(np.float64) ** 2, np.ones(width) / width, mode="same")


def test_sentences_have_syllables_and_pauses_and_the_mouth_follows_them():
    item = synthesize_item("sentence", np.random.default_rng(7))
    env = _energy(item.signal, round(0.02 * RATE))
    loud = env > 0.05 * env.max()
    onsets = np.count_nonzero(np.diff(loud.astype(int)) == 1)
    assert onsets >= 5  # a syllabic rhythm, not one continuous tone
    r = np.corrcoef(np.sqrt(np.maximum(env, 0.0)), item.opening)[0, 1]
    assert r > 0.5  # opening follows the syllable envelope


def test_speech_correlates_with_one_clear_peak():
    """Jittered, gliding F0 and aspiration noise: never periodic, one whitened peak.

    The plain autocorrelation keeps a sidelobe at the pitch period (voiced speech is
    locally periodic, as real speech is) but well below the peak; whitened (PHAT, as the
    sync correlates) nothing but the peak remains.
    """
    for seed in range(4):
        x = synthesize_item("sentence", np.random.default_rng(seed)).signal.astype(float)
        n = x.shape[0]
        spec = np.fft.rfft(x, 2 * n)
        plain = np.fft.irfft(spec * np.conj(spec))[:n]
        plain /= plain[0]
        beyond_f1 = round(0.004 * RATE)  # past the first formant's ringing
        assert np.max(np.abs(plain[beyond_f1:])) < 0.75
        power = np.abs(spec) ** 2
        white = np.fft.irfft(spec * np.conj(spec) / (power + 1e-9 * power.max()))[:n]
        white /= white[0]
        assert np.max(np.abs(white[5:])) < 0.05


# --------------------------------------------------------------------------- acoustics


def _sinc_at(y, positions, half=128, beta=10.0):
    out = np.empty(positions.shape[0])
    for n, p in enumerate(positions):
        i = int(np.floor(p))
        k = np.arange(i - half + 1, i + half + 1)
        t = k - p
        w = np.i0(beta * np.sqrt(np.clip(1 - (t / half) ** 2, 0, 1))) / np.i0(beta)
        out[n] = np.dot(y[k], np.sinc(t) * w)
    return out


def _timing_error(rendered, reference, positions, gain):
    """Least-squares time shift (samples) and relative error of ``rendered``."""
    ref = gain * _sinc_at(reference, positions)
    der = gain * (_sinc_at(reference, positions + 0.01) - ref / gain) / 0.01
    e = rendered - ref
    return float(np.dot(e, der) / np.dot(der, der)), float(np.std(e) / np.std(ref))


def _filtered(x, h, centre, spans):
    """``np.convolve(x, h)[centre : centre + x.size]`` in float64, direct, on the sample
    ranges ``spans`` only (NaN elsewhere): the timing checks read a few windows of it."""
    x = np.asarray(x, np.float64)
    pad = h.shape[0] - 1
    xp = np.concatenate([np.zeros(pad), x, np.zeros(pad)])
    out = np.full(x.shape[0], np.nan)
    for a, b in spans:
        out[a:b] = np.convolve(xp[centre + a : centre + b + pad], h, "valid")
    return out


def _span(positions, half=128):
    """The samples :func:`_sinc_at` reads around ``positions`` (and 0.01 past them)."""
    first, last = int(np.floor(positions.min())), int(np.floor(positions.max()))
    return first - half - 1, last + half + 2


@pytest.fixture(scope="module")
def broadband():
    rng = np.random.default_rng(3)
    x = rng.standard_normal(RATE * 60)
    sos = signal.butter(6, [200, 12000], "bandpass", fs=RATE, output="sos")
    return signal.sosfiltfilt(sos, x).astype(np.float32)


def test_dat_clock_is_rendered_exactly(broadband):
    start_s, drift_ppm = 1.2345678, 73.3
    dat = acoustics.render_dat(
        broadband,
        RATE,
        np.random.default_rng(0),
        start_s=start_s,
        drift_ppm=drift_ppm,
        duration_s=50.0,
        snr_db=200.0,
    )
    assert dat.shape == (50 * RATE, 2) and dat.dtype == np.float32
    kernels, centre = acoustics._dat_kernels(RATE)
    windows = [np.arange(j0, j0 + 2000) for j0 in (5000, 20 * RATE, 49 * RATE)]
    # DAT sample j lies at timeline time start_s + j / (rate (1 + drift))
    positions = [start_s * RATE + j / (1 + drift_ppm * 1e-6) for j in windows]
    ref0 = _filtered(broadband, kernels[0], centre, [_span(p) for p in positions])
    for j, pos in zip(windows, positions, strict=True):
        j0 = j[0]
        shift, rel = _timing_error(dat[j, 0], ref0, pos, acoustics._DAT_GAINS[0])
        assert abs(shift) < 0.01, (j0, shift)
        assert rel < 1e-3


def test_camera_mic_is_on_the_video_clock(broadband):
    delay = 0.0012345
    cam = acoustics.render_camera_mic(
        broadband, RATE, np.random.default_rng(1), snr_db=200.0, delay_s=delay
    )
    assert cam.shape == broadband.shape
    bp = acoustics._bandpass_kernel(RATE, (150.0, 5000.0))
    c = (bp.shape[0] - 1) // 2
    j = np.arange(30 * RATE, 30 * RATE + 2000)
    ref = _filtered(broadband, bp, c, [_span(j - delay * RATE)])
    shift, rel = _timing_error(cam[j], ref, j - delay * RATE, 0.25)
    assert abs(shift) < 0.01 and rel < 1e-3


def test_dat_offset_formula_matches_the_rendering():
    """The source at timeline t_k appears in the DAT at dat_offset_s(t_k, ...)."""
    x = np.zeros(RATE * 20, np.float32)
    t_k = 12.5
    x[round(t_k * RATE)] = 1.0  # a click at t_k
    start_s, drift = 0.75, 250.0
    dat = acoustics.render_dat(
        x,
        RATE,
        np.random.default_rng(0),
        start_s=start_s,
        drift_ppm=drift,
        duration_s=19.0,
        snr_db=300.0,
    )
    ch = dat[:, 0].astype(float)
    i = int(np.argmax(ch))
    peak = i + 0.5 * (ch[i - 1] - ch[i + 1]) / (ch[i - 1] - 2 * ch[i] + ch[i + 1])
    expected = acoustics.dat_offset_s(t_k, start_s, drift) * RATE
    assert abs(peak - expected) < 0.05


def test_blocks_give_the_same_recording_and_a_memmap_works(tmp_path, broadband):
    src = np.lib.format.open_memmap(
        tmp_path / "s.npy", mode="w+", dtype=np.float32, shape=broadband.shape
    )
    src[:] = broadband
    kw = {"start_s": -0.5, "drift_ppm": -20.0, "duration_s": 30.0}
    whole = acoustics.render_dat(broadband, RATE, np.random.default_rng(4), **kw)
    blocks = list(
        acoustics.iter_dat(src, RATE, np.random.default_rng(4), block_frames=30001, **kw)
    )
    assert {b.shape[0] for b in blocks[:-1]} == {30001}
    np.testing.assert_allclose(np.concatenate(blocks), whole, atol=2e-6)
    cam = list(
        acoustics.iter_camera_mic(
            src,
            RATE,
            np.random.default_rng(5),
            start_s=3.0,
            duration_s=10.0,
            rt60_s=0.3,
            block_frames=65536,
        )
    )
    assert sum(b.shape[0] for b in cam) == 10 * RATE


def test_noise_levels_follow_the_snr():
    """Noise RMS = gain x active speech RMS x 10^(-snr/20) (camera and DAT ch0)."""
    item = synthesize_item("sentence", np.random.default_rng(0))
    pad = np.zeros(RATE, np.float32)
    level = acoustics.active_rms(np.concatenate([pad, item.signal, pad]), RATE)
    assert level == pytest.approx(acoustics.active_rms(item.signal, RATE), rel=0.02)
    quiet = np.zeros(4 * RATE, np.float32)  # what is left is the noise alone
    for snr in (0.0, 20.0):
        rng = np.random.default_rng(1)
        noise = np.concatenate(
            list(
                acoustics.iter_camera_mic(
                    quiet, RATE, rng, snr_db=snr, gain=0.25, reference_rms=level
                )
            )
        )
        assert np.std(noise) == pytest.approx(0.25 * level * 10 ** (-snr / 20), rel=0.05)
        dat = np.concatenate(
            list(
                acoustics.iter_dat(
                    quiet,
                    RATE,
                    rng,
                    start_s=0.0,
                    drift_ppm=0.0,
                    duration_s=4.0,
                    snr_db=snr,
                    reference_rms=level,
                )
            )
        )
        expected = acoustics._DAT_GAINS[0] * level * 10 ** (-snr / 20)
        assert np.std(dat[:, 0]) == pytest.approx(expected, rel=0.05)
        assert np.std(dat[:, 1]) > np.std(dat[:, 0])  # the chest omni is noisier
