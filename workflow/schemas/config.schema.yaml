$schema: "https://json-schema.org/draft/2020-12/schema"
description: the workflow configuration (config/config.yaml)
type: object
additionalProperties: false
required: [corpus, speakers, inventory]
properties:
  corpus:
    type: object
    additionalProperties: false
    required: [name, version]
    properties:
      name:
        type: string
        pattern: "^[A-Za-z0-9][A-Za-z0-9._-]*$"
      version:
        type: string
        description: semantic version of the corpus content
        pattern: "^(0|[1-9][0-9]*)\\.(0|[1-9][0-9]*)\\.(0|[1-9][0-9]*)(-[0-9A-Za-z.-]+)?$"
      root:
        type: string
        default: corpus
      date:
        type: [string, "null"]
        default: null
      # the dataset card (README.md in the bag) and croissant.json
      title: {type: string, description: human-readable corpus name}
      description: {type: string, description: a paragraph on what the corpus is}
      license: {type: string, description: licence URL or SPDX identifier}
      citation: {type: string, description: how to cite the corpus (text or BibTeX)}
      url: {type: string, description: home page of the corpus}
      creators:
        type: array
        items: {type: string}
        default: []
        description: people who made the corpus
  speakers:
    type: array
    minItems: 1
    uniqueItems: true
    items:
      type: string
      pattern: "^[A-Za-z0-9]+$"
  inventory:
    type: string
  texts:
    type: [string, "null"]
    default: null
  sync:
    type: object
    additionalProperties: false
    default: {}
    properties:
      window_s: {type: number, exclusiveMinimum: 0, default: 2.0}
      hop_s: {type: number, exclusiveMinimum: 0, default: 1.0}
      max_residual_ms: {type: number, exclusiveMinimum: 0, default: 0.5}
      min_windows: {type: integer, minimum: 2, default: 4}
  normalize:
    type: object
    additionalProperties: false
    default: {}
    properties:
      method: {enum: [rigid, affine], default: rigid}
      max_gap_s: {type: number, minimum: 0, default: 0.1}
      min_singular_mm:
        type: number
        minimum: 0
        default: 5.0
        description: conditioning bound on the centred references, mm (normalize and reference)
      pose_smooth_s:
        type: number
        minimum: 0
        default: 0.02
        description: Gaussian sigma of the head pose smoothing, s (0 = raw per-frame fits)
      min_refs:
        type: [integer, "null"]
        minimum: 3
        default: null
        description: fewest visible references per frame (null = 3 rigid, 4 affine)
      max_rms_mm:
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
        description: frames whose reference fit is worse than this are invalid (null = no bound)
  facemap:
    type: object
    additionalProperties: false
    default: {}
    properties:
      max_error_mm: {type: number, exclusiveMinimum: 0, default: 0.1}
      max_components: {type: integer, minimum: 1, default: 512}
  proxy:
    type: object
    additionalProperties: false
    default: {}
    properties:
      enabled:
        description: >-
          write the MP4 proxies (video_mp4/<item>.mp4) into the release; false builds
          the release without them (the viewer then encodes its videos from the DV)
        type: boolean
        default: true
      preset:
        enum: [ultrafast, superfast, veryfast, faster, fast, medium, slow, slower, veryslow]
        default: ultrafast
      crf: {type: integer, minimum: 0, maximum: 51, default: 23}
      keyint: {type: integer, minimum: 1, default: 15}
      audio_kbps: {type: integer, minimum: 16, maximum: 512, default: 192}
  viewer:
    type: object
    additionalProperties: false
    default: {}
    properties:
      enabled:
        description: >-
          write the viewer pages (results/viewer/<speaker>-<pattern>.html); false
          leaves them out of the build (`corpus-tools view` still writes one on demand)
        type: boolean
        default: true
      embed_max_mb:
        description: >-
          largest viewer page, in MB of media (MP4 proxies, face clips, markers), that
          holds its media itself; a larger pattern's page links them in
          results/viewer/<speaker>-<pattern>_files/ beside it (0: always link)
        type: number
        minimum: 0
        default: 64
