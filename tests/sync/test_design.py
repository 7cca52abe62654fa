"""corpus_tools.sync._design against scipy itself: the same floats, bit for bit.

The sync's filters, tapers, Theil-Sen line and t/z ratio are computed without importing
scipy.signal or scipy.stats (seconds of CPU per job); their results must be exactly
scipy's, or the sync JSONs (and the committed sample record) would change. Each function
is compared with ``==`` on the arrays and floats over the parameters the sync uses and
over seeded random ones (ties, duplicated x, uneven spacing for Theil-Sen).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import signal, stats

from corpus_tools.sync import SyncParams
from corpus_tools.sync import _design as design
from corpus_tools.sync._stream import _mid_rate


def _same(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype == b.dtype and a.shape == b.shape
    bits = np.dtype(f"u{a.dtype.itemsize}")
    assert np.array_equal(a.view(bits), b.view(bits))  # the bits, not ~equal


def _sync_designs() -> list[tuple[int, object, float, bool, object]]:
    """The firwin calls of the sync's envelope (``_Envelope``) for its rates."""
    out: list[tuple[int, object, float, bool, object]] = []
    p = SyncParams()
    for rate in (48000, 44100, 32000, 96000):
        rm = _mid_rate(rate, p)
        lo, hi = p.band_hz
        q = rm // p.coarse_rate_hz
        rc = p.coarse_rate_hz
        out.append((int(4 * rm / lo) | 1, [lo, min(hi, 0.45 * rm)], rm, False, "hamming"))
        out.append((8 * q + 1, p.coarse_cutoff_hz, rm, True, ("kaiser", 8.0)))
        out.append((int(2 * rc) | 1, 3.0, rc, False, "hamming"))
    return out


@pytest.mark.parametrize("numtaps, cutoff, fs, pass_zero, window", _sync_designs())
def test_firwin_is_scipys_for_the_sync_filters(numtaps, cutoff, fs, pass_zero, window):
    want = signal.firwin(numtaps, cutoff, fs=fs, pass_zero=pass_zero, window=window)
    got = design.firwin(numtaps, cutoff, fs=fs, pass_zero=pass_zero, window=window)
    _same(got, want)
    _same(got.astype(np.float32), want.astype(np.float32))  # as _StreamFIR keeps them


def test_firwin_is_scipys_on_random_designs():
    rng = np.random.default_rng(17)
    for _ in range(300):
        fs = float(rng.choice([100.0, 400.0, 8000.0, 12000.0, 48000.0]))
        kind = rng.integers(3)
        pass_zero = bool(kind == 0)
        numtaps = int(rng.integers(3, 400)) | 1
        if kind == 2:  # band-pass
            edges = np.sort(rng.uniform(0.01, 0.99, 2)) * fs / 2
            cutoff: object = [float(e) for e in edges]
        else:
            cutoff = float(rng.uniform(0.01, 0.99) * fs / 2)
        window: object = (
            "hamming" if rng.integers(2) else ("kaiser", float(rng.uniform(0.5, 14.0)))
        )
        want = signal.firwin(numtaps, cutoff, fs=fs, pass_zero=pass_zero, window=window)
        got = design.firwin(numtaps, cutoff, fs=fs, pass_zero=pass_zero, window=window)
        _same(got, want)


def test_firwin_refuses_what_it_does_not_offer():
    with pytest.raises(ValueError, match="inside"):
        design.firwin(11, 5000.0, fs=8000.0)
    with pytest.raises(ValueError, match="window"):
        design.firwin(11, 1000.0, fs=8000.0, window="hann")


def test_tukey_is_scipys():
    p = SyncParams()
    rng = np.random.default_rng(5)
    cases = [(round(p.window_s * r) // f, 0.1) for r in (48000, 12000) for f in (1, 4)]
    cases += [
        (int(rng.integers(2, 5000)), float(rng.uniform(0.01, 0.99))) for _ in range(200)
    ]
    for n, alpha in cases:
        _same(design.tukey(n, alpha), signal.windows.tukey(n, alpha))


def test_theil_sen_is_scipys():
    rng = np.random.default_rng(8)
    for i in range(400):
        n = int(rng.integers(3, 300))
        x = np.sort(rng.uniform(0, 3000, n))
        if i % 3 == 0:
            x = np.round(x / 50) * 50  # repeated x: pairs with dx = 0 are skipped
        y = 0.4 + 30e-6 * x + rng.normal(0, 1e-4, n)
        bad = rng.random(n) < 0.2
        y[bad] += rng.uniform(-0.05, 0.05, bad.sum())  # wild windows
        if i % 5 == 0:
            y = np.round(y, 4)  # tied y
        slope, icpt, _, _ = stats.theilslopes(y, x)
        assert design.theil_sen(y, x) == (float(slope), float(icpt))


def test_t_over_z_is_scipys():
    q = 0.99865
    for dof in [*range(1, 200), 500, 1000, 10**5]:
        want = float(stats.t.ppf(q, dof) / stats.norm.ppf(q))
        assert design.t_over_z(q, dof) == want


def test_sync_job_imports_neither_scipy_signal_nor_stats():
    code = (
        "import sys; import corpus_tools.commands.sync, corpus_tools.commands.tape_drift;"
        "print(sorted(m for m in sys.modules if m.startswith(('scipy.signal', "
        "'scipy.stats'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"
