$schema: "https://json-schema.org/draft/2020-12/schema"
description: one row of a marker layout (config/layouts/*.tsv)
type: object
additionalProperties: false
required: [name, region, side, role, patterns, x_mm, y_mm, z_mm]
properties:
  name: {type: string, pattern: "^[a-z][a-z0-9_]*$"}
  region: {enum: [eyebrow, eye, nose, lip, cheek, contour, jaw, neck, forehead]}
  side: {enum: [l, r, m]}
  role: {enum: [head_ref, neck_ref, face, neck]}
  patterns: {type: string, pattern: "^(full|half|forehead)(,(full|half|forehead))*$"}
  x_mm: {type: number}
  y_mm: {type: number}
  z_mm: {type: number}
