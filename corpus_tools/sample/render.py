"""DV pictures of the synthetic speaker: a flat cartoon face driven by the true markers.

The picture is there so that a person who opens a clip sees the right thing: the face, the
mouth opening and closing with the speech, blinks, and the marker dots of the pattern
moving with the head. It is an orthographic front view of the lab (the camera looks along
lab +Y from in front of the speaker): image column ``u = 360 + s * X`` and row
``v = 240 - s * (Z - 1528)`` with ``s`` = :data:`PX_PER_MM` (1.8 px/mm), so the whole face
and the neck references fit in the 720 x 480 frame. The speaker's left (+X) is on the
image right, as in any picture of a person facing the camera.

The face outline is drawn from the whole 137-marker model for every pattern (the speaker's
face is there even when only the forehead carries markers); the dots are the pattern's
markers only: head references yellow, face white, neck cyan. Plain numpy drawing (a
scanline polygon fill and sampled line segments), a few milliseconds per frame.
"""

from __future__ import annotations

import numpy as np

from corpus_tools.session.layout import Layout

WIDTH, HEIGHT = 720, 480
PX_PER_MM = 1.8
_CENTRE_Z_MM = 1528.0  # lab height at the image centre row

_BG_TOP = np.array([52, 64, 84], np.float64)
_BG_BOTTOM = np.array([22, 28, 38], np.float64)
_SKIN = (226, 188, 162)
_NECK = (206, 168, 142)
_LINE = (128, 74, 60)
_LIPS = (186, 86, 92)
_MOUTH = (58, 18, 26)
_EYE = (44, 36, 38)
_BROW = (96, 62, 44)
_DOT = {"head_ref": (255, 224, 64), "neck_ref": (90, 230, 240), "face": (255, 255, 255)}
_DOT["neck"] = _DOT["neck_ref"]

_LIP_UPPER = (
    "lip_corner_r", "lip_upper_r_3", "lip_upper_r_2", "lip_upper_r_1", "lip_upper_mid",
    "lip_upper_l_1", "lip_upper_l_2", "lip_upper_l_3", "lip_corner_l",
)  # fmt: skip
_LIP_LOWER = (
    "lip_corner_r", "lip_lower_r_3", "lip_lower_r_2", "lip_lower_r_1", "lip_lower_mid",
    "lip_lower_l_1", "lip_lower_l_2", "lip_lower_l_3", "lip_corner_l",
)  # fmt: skip
_CONTOUR = (
    "contour_r_temple", "contour_r_1", "contour_r_2", "contour_r_3", "contour_r_4",
    "contour_r_5", "contour_r_6", "contour_chin", "contour_l_6", "contour_l_5",
    "contour_l_4", "contour_l_3", "contour_l_2", "contour_l_1", "contour_l_temple",
)  # fmt: skip


def _eye(side: str) -> tuple[str, ...]:
    e = f"eye_{side}_"
    return (
        e + "inner", e + "upper_1", e + "upper_2", e + "upper_3", e + "outer",
        e + "lower_3", e + "lower_2", e + "lower_1",
    )  # fmt: skip


def _brow(side: str) -> tuple[str, ...]:
    return tuple(f"eyebrow_{side}_{k}" for k in (1, 2, 3, 4, 5))


_NOSE = ("nose_bridge_upper", "nose_bridge_lower", "nose_tip")
_NOSTRILS = ("nose_l_ala", "nose_tip", "nose_r_ala")


def project(lab_mm: np.ndarray) -> np.ndarray:
    """Image coordinates ``(..., 2)`` (column, row; px) of lab points ``(..., 3)`` mm."""
    u = WIDTH / 2 + PX_PER_MM * lab_mm[..., 0]
    v = HEIGHT / 2 - PX_PER_MM * (lab_mm[..., 2] - _CENTRE_Z_MM)
    return np.stack([u, v], axis=-1)


def fill_polygon(img: np.ndarray, pts: np.ndarray, color: tuple[int, int, int]) -> None:
    """Fill the polygon ``pts`` (``(k, 2)`` column, row) in place (even-odd rule)."""
    if pts.shape[0] < 3 or not np.all(np.isfinite(pts)):
        return
    r0 = max(0, int(np.ceil(pts[:, 1].min())))
    r1 = min(img.shape[0] - 1, int(np.floor(pts[:, 1].max())))
    if r1 < r0:
        return
    rows = np.arange(r0, r1 + 1, dtype=np.float64)[:, None]
    x0, y0 = pts[:, 0][None], pts[:, 1][None]
    x1, y1 = np.roll(pts[:, 0], -1)[None], np.roll(pts[:, 1], -1)[None]
    crosses = (y0 <= rows) != (y1 <= rows)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x0 + (rows - y0) * (x1 - x0) / (y1 - y0)
    xs = np.sort(np.where(crosses, xs, np.inf), axis=1)
    counts = crosses.sum(axis=1).tolist()
    width = img.shape[1]
    lo = np.clip(np.ceil(xs), 0, width).astype(np.int64).tolist()
    hi = np.clip(np.floor(xs) + 1, 0, width).astype(np.int64).tolist()
    colour = np.asarray(color, np.uint8)
    # One slice assignment per span: much faster than a boolean mask over the box.
    for r, (n, ls, hs) in enumerate(zip(counts, lo, hi, strict=True)):
        row = img[r0 + r]
        for p in range(0, n - 1, 2):
            if hs[p + 1] > ls[p]:
                row[ls[p] : hs[p + 1]] = colour


def draw_polyline(
    img: np.ndarray, pts: np.ndarray, color: tuple[int, int, int], closed: bool = False
) -> None:
    """Draw connected segments through ``pts`` (``(k, 2)``), 2 px wide, in place."""
    if closed:
        pts = np.concatenate([pts, pts[:1]])
    a, b = pts[:-1], pts[1:]
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    a, b = a[ok], b[ok]
    if a.shape[0] == 0:
        return
    n = int(np.ceil(np.max(np.abs(b - a)))) + 2
    t = np.linspace(0.0, 1.0, n)[None, :, None]
    p = (a[:, None] + t * (b - a)[:, None]).reshape(-1, 2)
    c = np.rint(p[:, 0]).astype(np.int64)
    r = np.rint(p[:, 1]).astype(np.int64)
    # the 2 x 2 pixels at and right/below each sample point, set in one assignment
    height, width = img.shape[:2]
    cc = (c[None] + np.array([0, 1, 0, 1])[:, None]).ravel()
    rr = (r[None] + np.array([0, 0, 1, 1])[:, None]).ravel()
    inside = (cc >= 0) & (cc < width) & (rr >= 0) & (rr < height)
    img[rr[inside], cc[inside]] = color


def draw_dots(
    img: np.ndarray, pts: np.ndarray, colors: np.ndarray, radius: int = 1
) -> None:
    """Square dots (side ``2 * radius + 1`` px) at ``pts`` (``(k, 2)``), in place."""
    c = np.rint(pts[:, 0]).astype(np.int64)
    r = np.rint(pts[:, 1]).astype(np.int64)
    for dc in range(-radius, radius + 1):
        for dr in range(-radius, radius + 1):
            cc, rr = c + dc, r + dr
            inside = (cc >= 0) & (cc < img.shape[1]) & (rr >= 0) & (rr < img.shape[0])
            img[rr[inside], cc[inside]] = colors[inside]


class FaceRenderer:
    """Draws frames from the full-layout marker positions and the head and torso poses.

    Parameters
    ----------
    full_layout
        The whole layout (the face outline uses all its markers).
    pattern_names
        Markers of the pattern, drawn as dots.
    """

    def __init__(self, full_layout: Layout, pattern_names: tuple[str, ...]):
        names = full_layout.names
        self._index = {n: i for i, n in enumerate(names)}
        idx = self._idx
        self._upper = idx(_LIP_UPPER)
        self._lower = idx(_LIP_LOWER)
        self._contour = idx(_CONTOUR)
        self._eyes = (idx(_eye("l")), idx(_eye("r")))
        self._brows = (idx(_brow("l")), idx(_brow("r")))
        self._nose = idx(_NOSE)
        self._nostrils = idx(_NOSTRILS)
        role = {m.name: m.role for m in full_layout.markers}
        self._dots = idx(pattern_names)
        self._dot_colors = np.array([_DOT[role[n]] for n in pattern_names], np.uint8)
        tpl = full_layout.template()
        rest_gap = tpl[self._upper, 1] - tpl[self._lower, 1]
        self._rest_gap_mm = rest_gap  # lip thickness at rest, per column of the mouth
        grad = np.linspace(0.0, 1.0, HEIGHT)[:, None, None]
        bg = _BG_TOP * (1.0 - grad) + _BG_BOTTOM * grad
        # C order: each frame starts as a plain copy of it (a broadcast's astype keeps
        # the broadcast's stride order, and copying that transposes every frame)
        self._background = np.ascontiguousarray(
            np.broadcast_to(bg, (HEIGHT, WIDTH, 3)).astype(np.uint8)
        )
        ang = np.linspace(0.0, 2.0 * np.pi, 72, endpoint=False)
        self._head_outline = np.stack(
            [82.0 * np.cos(ang), -28.0 + 104.0 * np.sin(ang), np.zeros_like(ang)], axis=1
        )
        self._neck_outline = np.array(
            [[-52.0, -95.0, -10.0], [52.0, -95.0, -10.0], [78.0, -240.0, -10.0],
             [-78.0, -240.0, -10.0]]
        )  # fmt: skip

    def _idx(self, names: tuple[str, ...]) -> np.ndarray:
        return np.array([self._index[n] for n in names], np.int64)

    def frame(
        self,
        lab_mm: np.ndarray,
        head_r: np.ndarray,
        head_t_mm: np.ndarray,
        torso_r: np.ndarray,
        torso_t_mm: np.ndarray,
    ) -> np.ndarray:
        """One (480, 720, 3) uint8 RGB picture.

        ``lab_mm`` is ``(137, 3)``: the true lab position of every layout marker; the
        poses place the head outline and the neck.
        """
        img = self._background.copy()
        fill_polygon(img, project(self._neck_outline @ torso_r.T + torso_t_mm), _NECK)
        fill_polygon(img, project(self._head_outline @ head_r.T + head_t_mm), _SKIN)
        px = project(lab_mm)
        up, lo = px[self._upper], px[self._lower]
        fill_polygon(img, np.concatenate([up, lo[::-1][1:-1]]), _LIPS)
        # Mouth opening: the lips' separation beyond their thickness at rest.
        mid = 0.5 * (up + lo)
        sep = lo - up
        dist = np.linalg.norm(sep, axis=1)
        rest = PX_PER_MM * self._rest_gap_mm
        half = 0.5 * np.clip(dist - 0.85 * rest, 0.0, None)
        unit = sep / np.maximum(dist, 1e-9)[:, None]
        inner_up = mid - half[:, None] * unit
        inner_lo = mid + half[:, None] * unit
        if np.max(half) > 0.5:
            fill_polygon(img, np.concatenate([inner_up, inner_lo[::-1][1:-1]]), _MOUTH)
        draw_polyline(img, up, _LINE)
        draw_polyline(img, lo, _LINE)
        for eye in self._eyes:
            fill_polygon(img, px[eye], _EYE)
            draw_polyline(img, px[eye], _LINE, closed=True)
        for brow in self._brows:
            draw_polyline(img, px[brow], _BROW)
        draw_polyline(img, px[self._nose], _LINE)
        draw_polyline(img, px[self._nostrils], _LINE)
        draw_polyline(img, px[self._contour], _LINE)
        draw_dots(img, px[self._dots], self._dot_colors)
        return img
