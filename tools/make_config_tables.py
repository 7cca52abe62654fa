"""Write config/inventory.tsv and config/layouts/atr137.tsv (outputs are committed).

The tables are data, committed and reviewed as such; this script documents how the
template head positions were made so they can be regenerated or edited consistently.

Template head frame (mm): origin at the midpoint of the two temple markers, +x towards
the speaker's left temple, +y up, +z forward (out of the face, towards the camera).
Side ``l`` is the speaker's left, ``r`` the speaker's right, ``m`` the midline.
"""

from __future__ import annotations

import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def inventory_rows() -> list[tuple[str, str, str]]:
    """The 875 ATR prompt items: 503 sentences, 216 words, 101 syllables, 55 digits."""
    rows = []
    for subset in "abcdefghi":
        rows += [(f"{subset}{i:02d}", "sentence", subset) for i in range(1, 51)]
    rows += [(f"j{i:02d}", "sentence", "j") for i in range(1, 54)]
    rows += [(f"w{i:03d}", "word", "w") for i in range(1, 217)]
    rows += [(f"s{i:03d}", "syllable", "s") for i in range(1, 102)]
    rows += [(f"da{i:02d}", "digit_alpha", "da") for i in range(1, 56)]
    return rows


def face_z(x: float, y: float) -> float:
    """Depth of a plausible face surface at frontal position (x, y), before recentring."""
    if y < -105:  # neck and upper chest
        half_width = 62.0
        depth = 58.0 if y > -150 else 70.0
        return depth * math.sqrt(max(0.05, 1 - (x / half_width) ** 2))
    half_width = 80.0 if y > -70 else 80.0 - (-70.0 - y) * 0.45
    depth = 92.0 if y > -60 else 92.0 - (-60.0 - y) * 0.35
    z = depth * math.sqrt(max(0.05, 1 - (x / half_width) ** 2))
    if -36 < y < 12:  # nose ridge, rising to the tip
        ridge = 8.0 + 14.0 * min(1.0, (12 - y) / 40.0)
        z += ridge * math.exp(-((x / 10.0) ** 2))
    z += 6.0 * math.exp(-((x / 18.0) ** 2) - ((y + 56.0) / 8.0) ** 2)  # lips
    z -= 6.0 * math.exp(-(((abs(x) - 33.0) / 12.0) ** 2) - ((y - 18.0) / 7.0) ** 2)  # eyes
    return z


def layout_rows() -> list[dict[str, object]]:
    """137 markers: name, region, side, role, frontal position (x, y) in mm."""
    markers: list[tuple[str, str, str, str, float, float]] = []

    def both(stem: str, region: str, role: str, x: float, y: float) -> None:
        """Add a marker and its mirror image: ``stem`` holds ``{s}`` for the side."""
        markers.append((stem.format(s="l"), region, "l", role, abs(x), y))
        markers.append((stem.format(s="r"), region, "r", role, -abs(x), y))

    def mid(name: str, region: str, role: str, y: float) -> None:
        markers.append((name, region, "m", role, 0.0, y))

    # forehead 4: head references
    both("forehead_{s}_1", "forehead", "head_ref", 15, 62)
    both("forehead_{s}_2", "forehead", "head_ref", 42, 58)
    # eyebrow 17
    mid("eyebrow_glabella", "eyebrow", "face", 32)
    for i, (x, y) in enumerate([(14, 36), (24, 39), (34, 40), (44, 39), (54, 36)], 1):
        both(f"eyebrow_{{s}}_{i}", "eyebrow", "face", x, y)
    for i, (x, y) in enumerate([(20, 47), (35, 49), (50, 46)], 6):
        both(f"eyebrow_{{s}}_{i}", "eyebrow", "face", x, y)
    # eye contour 17 (eye centre at |x| = 33, y = 18; opening about 24 x 8 mm)
    mid("eye_nasion", "eye", "face", 20)
    both("eye_{s}_inner", "eye", "face", 17, 18)
    both("eye_{s}_outer", "eye", "face", 49, 18)
    for i, dx in enumerate([-8, 0, 8], 1):
        both(f"eye_{{s}}_upper_{i}", "eye", "face", 33 + dx, 25 - abs(dx) * 0.25)
        both(f"eye_{{s}}_lower_{i}", "eye", "face", 33 + dx, 11 + abs(dx) * 0.25)
    # nose 7: two bridge markers are head references
    mid("nose_bridge_upper", "nose", "head_ref", 8)
    mid("nose_bridge_lower", "nose", "head_ref", -8)
    mid("nose_tip", "nose", "face", -28)
    both("nose_{s}_side", "nose", "face", 12, -14)
    both("nose_{s}_ala", "nose", "face", 16, -32)
    # lips 17 (mouth centre at y = -56)
    mid("lip_philtrum", "lip", "face", -44)
    mid("lip_upper_mid", "lip", "face", -50)
    mid("lip_lower_mid", "lip", "face", -62)
    both("lip_corner_{s}", "lip", "face", 25, -56)
    for i, (x, yu, yl) in enumerate(
        [(8, -50.5, -61.5), (15, -51.5, -60), (21, -53.5, -58)], 1
    ):
        both(f"lip_upper_{{s}}_{i}", "lip", "face", x, yu)
        both(f"lip_lower_{{s}}_{i}", "lip", "face", x, yl)
    # cheeks 36: 3 columns x 6 rows per side
    k = 0
    for y in (2, -12, -26, -40, -54, -66):
        for x in (31, 45, 59):
            k += 1
            both(f"cheek_{{s}}_{k:02d}", "cheek", "face", x, y)
    # face contour 15: temples are head references
    mid("contour_chin", "contour", "face", -96)
    both("contour_{s}_temple", "contour", "head_ref", 68, 10)
    for i, (x, y) in enumerate(
        [(74, -8), (73, -28), (69, -48), (61, -66), (48, -80), (28, -91)], 1
    ):
        both(f"contour_{{s}}_{i}", "contour", "face", x, y)
    # jaw 10
    for i, (x, y) in enumerate([(9, -80), (20, -77), (32, -75), (44, -73), (53, -62)], 1):
        both(f"jaw_{{s}}_{i}", "jaw", "face", x, y)
    # neck 14: four references on the upper chest, ten on the neck
    mid("neck_ref_jugular", "neck", "neck_ref", -160)
    mid("neck_ref_sternum", "neck", "neck_ref", -185)
    both("neck_ref_{s}_clavicle", "neck", "neck_ref", 50, -168)
    for i, (x, y) in enumerate(
        [(12, -115), (30, -112), (18, -135), (38, -132), (50, -118)], 1
    ):
        both(f"neck_{{s}}_{i}", "neck", "neck", x, y)

    temple = next(m for m in markers if m[0] == "contour_l_temple")
    y0, z0 = temple[5], face_z(temple[4], temple[5])
    rows = []
    for name, region, side, role, x, y in markers:
        in_half = side in ("l", "m") or role in ("head_ref", "neck_ref")
        patterns = (
            ["full"]
            + (["half"] if in_half else [])
            + (["forehead"] if region == "forehead" else [])
        )
        rows.append(
            {
                "name": name,
                "region": region,
                "side": side,
                "role": role,
                "patterns": ",".join(patterns),
                "x_mm": round(x, 2),
                "y_mm": round(y - y0, 2),
                "z_mm": round(face_z(x, y) - z0, 2),
            }
        )
    return rows


def main() -> None:
    inv = ROOT / "config" / "inventory.tsv"
    inv.write_text(
        "item_id\tcategory\tsubset\n"
        + "".join(f"{i}\t{c}\t{s}\n" for i, c, s in inventory_rows()),
        encoding="utf-8",
    )
    rows = layout_rows()
    cols = list(rows[0])
    out = ROOT / "config" / "layouts" / "atr137.tsv"
    out.write_text(
        "\t".join(cols)
        + "\n"
        + "".join("\t".join(str(r[c]) for c in cols) + "\n" for r in rows),
        encoding="utf-8",
    )


if __name__ == "__main__":
    main()
