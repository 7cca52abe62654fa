$schema: "https://json-schema.org/draft/2020-12/schema"
description: one speaker (config/speakers/<id>.yaml)
type: object
additionalProperties: false
required: [id, raw, patterns, layout]
properties:
  id:
    type: string
    pattern: "^[A-Za-z0-9]+$"
  raw:
    type: string
    description: the raw session directory (<raw>/<pattern>/{dv,mocap,dat,takes.tsv,cuts.tsv})
  sample:
    type: object
    additionalProperties: false
    description: generate a synthetic raw session here instead of reading a captured one
    properties:
      seed: {type: integer, minimum: 0, default: 2004}
      items: {enum: [sample, all], default: sample}
  patterns:
    type: array
    minItems: 1
    uniqueItems: true
    items: {enum: [full, half, forehead]}
  layout:
    type: string
  coverage:
    enum: [warn, error]
    default: error
  acoustic_delay_s:
    type: number
    default: 0.0
  reference_frame:
    type: object
    additionalProperties: false
    description: >-
      per pattern, the frame (0-based, of the pattern's first take) that defines the
      reference pose; default the first frame with every head reference visible
    properties:
      full: {type: integer, minimum: 0}
      half: {type: integer, minimum: 0}
      forehead: {type: integer, minimum: 0}
  face:
    type: object
    additionalProperties: false
    properties:
      mesh: {type: string}
      placement: {type: string}
  propose:
    type: object
    additionalProperties: false
    description: >-
      cut proposals (corpus-tools propose-cuts), used for the takes that neither a
      reviewed list (config/cuts/<speaker>/<pattern>.tsv) nor the raw cuts.tsv covers
    default: {}
    properties:
      pre_roll_s:
        type: number
        minimum: 0
        maximum: 5
        default: 0.15
        description: seconds a cut holds before the detected speech onset
      post_roll_s:
        type: number
        minimum: 0
        maximum: 5
        default: 0.2
        description: seconds a cut holds after the detected speech offset
