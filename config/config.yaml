# The corpus this workflow builds. Validated against workflow/schemas/config.schema.yaml:
# an unknown or misspelt key is an error, not a silent default.
corpus:
  name: atr-av-sample
  version: 0.1.0
  # where releases are written: <root>/<name>-<version>/
  root: corpus
  # bag-info "Bagging-Date"; leave null so the bag is byte-deterministic
  date: null

# one file per speaker in config/speakers/<id>.yaml; list the ones to build
speakers:
  - SAMPLE

inventory: config/inventory.tsv
# optional prompt texts (item_id<TAB>text) from your own copy of the ATR prompts
texts: null

sync:
  window_s: 2.0
  hop_s: 1.0
  max_residual_ms: 0.5
  min_windows: 4

normalize:
  method: rigid
  max_gap_s: 0.1
  min_singular_mm: 5.0

facemap:
  max_error_mm: 0.1
  max_components: 16
