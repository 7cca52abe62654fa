$schema: "https://json-schema.org/draft/2020-12/schema"
description: one row of <raw>/<pattern>/cuts.tsv (tc_out is exclusive)
type: object
additionalProperties: false
required: [item_id, take, tc_in, tc_out]
properties:
  item_id: {type: string, pattern: "^[a-z]+[0-9]+$"}
  take: {type: string}
  tc_in: {type: string, pattern: "^[0-9]{2}:[0-9]{2}:[0-9]{2};[0-9]{2}$"}
  tc_out: {type: string, pattern: "^[0-9]{2}:[0-9]{2}:[0-9]{2};[0-9]{2}$"}
