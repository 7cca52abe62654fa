$schema: "https://json-schema.org/draft/2020-12/schema"
description: one row of <raw>/<pattern>/takes.tsv
type: object
additionalProperties: false
required: [take, dv, c3d, dat]
properties:
  take: {type: string, pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"}
  dv: {type: string, pattern: "\\.(dv|DV)$"}
  c3d: {type: string, pattern: "\\.(c3d|C3D)$"}
  dat: {type: string, pattern: "\\.(wav|WAV)$"}
