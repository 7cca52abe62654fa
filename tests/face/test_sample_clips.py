"""Every face clip of the sample release plays within ``facemap.max_error_mm``.

The clip is decoded with pygltflib (:func:`corpus_tools.face.gltf.load_glb_clip`), its
morph targets and weights evaluated at the mocap frames, and compared with the Parquet's
displacements (read through pandas) wherever the Parquet has a value.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml

from conftest import REPO
from corpus_tools.face.gltf import load_glb_clip, reconstruct_mm

pytestmark = pytest.mark.slow


def test_every_sample_clip_meets_the_configured_bound(sample_release):
    bound = yaml.safe_load((REPO / "config/config.yaml").read_text())["facemap"]
    bound = bound["max_error_mm"]
    index = pd.read_parquet(sample_release / "data" / "utterances.parquet")
    rows = index[index["face_glb_path"].notna()]
    assert len(rows) >= 12
    for row in rows.itertuples():
        clip = load_glb_clip(sample_release / "data" / row.face_glb_path)
        n = row.n_mocap_frames
        shown = reconstruct_mm(clip.targets_m, clip.key_weights[:n])
        fd = pd.read_parquet(sample_release / "data" / row.face_path)
        cols = ("dx", "dy", "dz")
        want = np.stack(
            [fd.pivot(index="frame", columns="vertex", values=c).to_numpy() for c in cols],
            axis=-1,
        )
        err = np.linalg.norm(shown - want, axis=2)
        known = np.isfinite(err)
        assert known.mean() > 0.5
        assert err[known].max() <= bound + 1e-6, row.utterance_id
        # the index reports what the clip reached, against the bound it was built to
        assert err[known].max() <= row.face_recon_max_mm + 1e-6
        assert row.face_recon_max_mm <= row.face_recon_bound_mm == bound
        assert row.face_pca_components < n
