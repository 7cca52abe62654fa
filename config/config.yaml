# The corpus this workflow builds. Validated against workflow/schemas/config.schema.yaml:
# an unknown or misspelt key is an error, not a silent default.
corpus:
  name: atr-av-sample
  version: 0.1.0
  # where releases are written: <root>/<name>-<version>/
  root: corpus
  # bag-info "Bagging-Date"; leave null so the bag is byte-deterministic
  date: null
  # the dataset card (README.md in the bag) and croissant.json
  title: ATR audio-visual speech corpus with facial motion capture (synthetic sample)
  description: >-
    A synthetic sample session in the layout of the ATR 2004 audio-visual speech
    corpus: per utterance DV video with an MP4 proxy, DAT audio synchronised to the
    video, raw motion-capture markers (C3D), markers with head motion removed, head
    pose and the motion mapped onto a face mesh. Made by corpus-tools from a generated
    session (no real speaker), to test and demonstrate the pipeline.
  license: https://creativecommons.org/publicdomain/zero/1.0/
  citation: >-
    atr-av-sample 0.1.0: a synthetic sample of an audio-visual speech corpus with
    facial motion capture, made by corpus-tools.
  # url: https://... (home page) and creators: [names] when there are any

# one file per speaker in config/speakers/<id>.yaml; list the ones to build
speakers:
  - SAMPLE

inventory: config/inventory.tsv
# optional prompt texts (item_id<TAB>text) from your own copy of the ATR prompts: the
# index's text column, and the cut proposer's expected lengths for the rows of a
# <raw>/<pattern>/script.tsv without a text of their own (the generated sample's
# script.tsv carries its texts)
texts: null

sync:
  window_s: 2.0
  hop_s: 1.0
  max_residual_ms: 0.5
  min_windows: 4

normalize:
  method: rigid
  max_gap_s: 0.1
  # conditioning bound on the centred head references, mm (normalize and reference)
  min_singular_mm: 5.0
  # Gaussian sigma of the head-pose smoothing, s (0 = raw per-frame fits)
  pose_smooth_s: 0.02
  # fewest visible references per frame (null: 3 rigid, 4 affine)
  min_refs: null
  # frames whose reference fit (RMS, mm) is worse are invalid (null: no bound)
  max_rms_mm: null

facemap:
  # each .glb reproduces its Parquet within max_error_mm (maximum over frames and
  # vertices); mocap noise is full rank, so that takes most of a clip's frames as
  # components: the cap is only a guard (a clip that reaches it records its error)
  max_error_mm: 0.1
  max_components: 512

# MP4 proxies (video_mp4/<item>.mp4): whether the release has them (false: a release of
# the studio formats only; the viewer then encodes its videos from the DV), libx264
# preset chosen by benchmarks/proxy_speed.py, quality (crf), keyframe distance in frames
# (seeking), AAC bit rate
proxy:
  enabled: true
  preset: ultrafast
  crf: 23
  keyint: 15
  audio_kbps: 192

# Viewer pages (results/viewer/<speaker>-<pattern>.html): a pattern whose media (MP4,
# face clips, markers) exceed embed_max_mb MB links them in a _files directory beside
# its page instead of embedding them (a full-size pattern holds about 600 MB); enabled:
# false leaves the pages out of the build (`corpus-tools view` writes one on demand)
viewer:
  enabled: true
  embed_max_mb: 64
