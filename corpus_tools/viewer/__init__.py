"""The corpus viewer: one self-contained HTML page per speaker and pattern.

Read :func:`corpus_tools.viewer.page.write_pages` first. A page embeds everything it
shows (no network, works from ``file://``): per utterance the MP4 (the release's proxy,
or one encoded from the DV clip and its WAV when the release has none), the face
``.glb`` and the head-frame markers, plus three.js and its GLTFLoader from the bundle
``assets/three-gltf.min.js`` (built from pinned npm packages by
``tools/build_viewer_bundle.py``). In the page one time cursor, the video's
``currentTime``, drives the face animation and the marker plots.
"""
