"""Filter design and small statistics the sync needs, without scipy.signal or scipy.stats.

Importing ``scipy.signal`` or ``scipy.stats`` would make every per-take sync job load
scipy.interpolate, scipy.optimize, scipy.spatial and each other for four small functions
(the cost is in ``benchmarks/README.md``). These are those functions, written with the
same floating-point operations in the same order as scipy's, so they return the same
floats bit for bit (the tests compare them with scipy itself): :func:`firwin`
(window-method FIR design, ``scipy.signal.firwin``), :func:`tukey`
(``scipy.signal.windows.tukey``), :func:`theil_sen` (``scipy.stats.theilslopes``) and
:func:`t_over_z` (a quantile of Student's t over the normal's, from ``scipy.special`` as
``scipy.stats`` computes them).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special


def _window(name: str | tuple[str, float], n: int) -> np.ndarray:
    """Symmetric window of ``n`` points: ``"hamming"`` or ``("kaiser", beta)``.

    Hamming: ``0.54 - 0.46 cos(2 pi k / (n - 1))``, summed as scipy's general cosine
    window sums it. Kaiser: ``I0(beta sqrt(1 - ((k - a) / a)^2)) / I0(beta)`` with
    ``a = (n - 1) / 2`` (Kaiser and Schafer, "On the use of the I0-sinh window for
    spectrum analysis", IEEE Trans. ASSP 28(1), 1980).
    """
    if n <= 1:
        return np.ones(n, dtype=np.float64)
    if name == "hamming":
        a = np.asarray([0.54, 1.0 - 0.54], dtype=np.float64)
        fac = np.linspace(-np.pi, np.pi, n, dtype=np.float64)
        w = np.zeros(n, dtype=np.float64)
        for i in range(a.shape[0]):
            w += a[i] * np.cos(i * fac)
        return w
    if isinstance(name, tuple) and name[0] == "kaiser":
        beta = name[1]
        k = np.arange(0, n, dtype=np.float64)
        alpha = (n - 1) / 2.0
        return special.i0(beta * np.sqrt(1 - ((k - alpha) / alpha) ** 2.0)) / special.i0(
            np.asarray(beta, dtype=np.float64)
        )
    raise ValueError(f"window {name!r}: only 'hamming' and ('kaiser', beta)")


def firwin(
    numtaps: int,
    cutoff: float | list[float],
    *,
    fs: float,
    pass_zero: bool = True,
    window: str | tuple[str, float] = "hamming",
) -> np.ndarray:
    """Linear-phase FIR taps by the window method, float64, scaled to unit pass-band gain.

    The ideal response (pass bands between the ``cutoff`` edges, Hz, a low-pass band
    first when ``pass_zero``) is a sum of sincs, ``h[m] = sum_b r_b sinc(r_b m) -
    l_b sinc(l_b m)`` with edges as fractions of Nyquist and ``m`` centred on the
    middle tap; it is multiplied by the window and divided by its response at the
    first pass band's centre (0 for a low-pass, Nyquist for a high-pass). The same as
    ``scipy.signal.firwin(numtaps, cutoff, fs=fs, pass_zero=pass_zero,
    window=window)`` (width, bandstop and the other windows are not offered). Oppenheim
    and Schafer, *Discrete-Time Signal Processing*, 3rd ed., section 7.5.
    """
    nyq = 0.5 * fs
    edges = np.atleast_1d(np.asarray(cutoff, dtype=np.float64)) / float(nyq)
    if edges.ndim != 1 or edges.size == 0 or edges.min() <= 0 or edges.max() >= 1:
        raise ValueError(f"cutoff {cutoff!r}: edges must lie strictly inside (0, fs/2)")
    if np.any(edges[1:] - edges[:-1] <= 0):
        raise ValueError(f"cutoff {cutoff!r}: edges must increase")
    pass_nyquist = (edges.size % 2 == 0) == pass_zero
    if pass_nyquist and numtaps % 2 == 0:
        raise ValueError("an even number of taps needs zero response at Nyquist")
    edges = np.concatenate((np.zeros(int(pass_zero)), edges, np.ones(int(pass_nyquist))))
    bands = np.reshape(edges, (-1, 2))
    alpha = 0.5 * (numtaps - 1)
    m = np.arange(0, numtaps, dtype=edges.dtype) - alpha
    h: np.ndarray | int = 0
    for j in range(bands.shape[0]):
        left, right = bands[j, 0], bands[j, 1]
        h += right * np.sinc(right * m)
        h -= left * np.sinc(left * m)
    assert isinstance(h, np.ndarray)
    h *= _window(window, numtaps)
    left, right = bands[0, ...]
    if left == 0:
        scale_frequency = 0.0
    elif right == 1:
        scale_frequency = 1.0
    else:
        scale_frequency = 0.5 * (left + right)
    c = np.cos(np.pi * m * scale_frequency)
    h /= np.sum(h * c)
    return h


def tukey(n: int, alpha: float) -> np.ndarray:
    """Symmetric Tukey (tapered cosine) window of ``n`` points, float64.

    Flat in the middle, a raised-cosine half period over ``alpha / 2`` of the length at
    each end (Harris, "On the use of windows for harmonic analysis with the discrete
    Fourier transform", Proc. IEEE 66(1), 1978). The same as
    ``scipy.signal.windows.tukey(n, alpha)`` for ``0 < alpha < 1``.
    """
    if not 0 < alpha < 1:
        raise ValueError(f"tukey alpha {alpha}: only 0 < alpha < 1")
    if n <= 1:
        return np.ones(n, dtype=np.float64)
    k = np.arange(0, n, dtype=np.float64)
    width = math.floor(alpha * (n - 1) / 2.0)
    k1 = k[0 : width + 1]
    k2 = k[width + 1 : n - width - 1]
    k3 = k[n - width - 1 :]
    w1 = 0.5 * (1 + np.cos(np.pi * (-1 + 2.0 * k1 / alpha / (n - 1))))
    w2 = np.ones(k2.shape)
    w3 = 0.5 * (1 + np.cos(np.pi * (-2.0 / alpha + 1 + 2.0 * k3 / alpha / (n - 1))))
    return np.concatenate((w1, w2, w3))


def theil_sen(y: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """Theil-Sen line ``(slope, intercept)`` of points ``(x, y)`` (at least two x differ).

    The slope is the median of the slopes between all pairs with ``x_i > x_j``; the
    intercept is ``median(y) - slope * median(x)`` (scipy's ``method='separate'``).
    The same floats as ``scipy.stats.theilslopes(y, x)[:2]``. H. Theil, Proc. KNAW 53,
    1950; P. K. Sen, J. American Statistical Association 63, 1379-1389, 1968.
    """
    y = np.array(y, dtype=float, copy=True).ravel()
    x = np.array(x, dtype=float, copy=True).ravel()
    if len(x) != len(y) or len(x) < 2:
        raise ValueError("theil_sen: x and y of one length >= 2")
    deltax = x[:, np.newaxis] - x
    deltay = y[:, np.newaxis] - y
    slopes = deltay[deltax > 0] / deltax[deltax > 0]
    slopes.sort()
    medslope = np.median(slopes)
    medinter = np.median(y) - medslope * np.median(x)
    return float(medslope), float(medinter)


def t_over_z(q: float, dof: int) -> float:
    """``t_q(dof) / z_q``: Student's t quantile over the standard normal's, at ``q``.

    From ``scipy.special.stdtrit`` and ``ndtri``, the functions behind
    ``scipy.stats.t.ppf`` and ``scipy.stats.norm.ppf`` (same floats).
    """
    return float(special.stdtrit(dof, q) / special.ndtri(q))
