"""The corpus viewer: one offline HTML page per speaker and pattern.

Read :func:`corpus_tools.viewer.page.write_pages` first. A page needs no network and
works from ``file://``; it embeds what it shows (a large pattern's page links its media
in a ``_files`` directory beside it instead): per utterance the MP4 (the release's proxy,
or one encoded from the DV clip and its WAV when the release has none), the face
``.glb`` and the head-frame markers, plus three.js and its GLTFLoader from the bundle
``assets/three-gltf.min.js`` (built from pinned npm packages by
``tools/build_viewer_bundle.py``). In the page one time cursor, the video's
``currentTime``, drives the face animation and the marker plots.
"""

EMBED_MAX_MB = 64.0
"""Default largest page (MB of media, before base64) written with its media embedded."""
