$schema: "https://json-schema.org/draft/2020-12/schema"
description: one row of a marker layout (config/layouts/*.tsv); cells are text, so the
  template positions are decimal numbers written as text (mm, head frame)
type: object
additionalProperties: false
required: [name, region, side, role, patterns, x_mm, y_mm, z_mm]
properties:
  name: {type: string, pattern: "^[a-z][a-z0-9_]*$"}
  region: {enum: [eyebrow, eye, nose, lip, cheek, contour, jaw, neck, forehead]}
  side: {enum: [l, r, m]}
  role: {enum: [head_ref, neck_ref, face, neck]}
  patterns: {type: string, pattern: "^(full|half|forehead)(,(full|half|forehead))*$"}
  x_mm: {type: string, pattern: "^[-+]?([0-9]+\\.?[0-9]*|\\.[0-9]+)([eE][-+]?[0-9]+)?$"}
  y_mm: {type: string, pattern: "^[-+]?([0-9]+\\.?[0-9]*|\\.[0-9]+)([eE][-+]?[0-9]+)?$"}
  z_mm: {type: string, pattern: "^[-+]?([0-9]+\\.?[0-9]*|\\.[0-9]+)([eE][-+]?[0-9]+)?$"}
