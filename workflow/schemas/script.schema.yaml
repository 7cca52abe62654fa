$schema: "https://json-schema.org/draft/2020-12/schema"
description: >-
  one row of <raw>/<pattern>/script.tsv: the teleprompter script, rows in reading order
  (an item listed twice was read again on request; a skipped item stays listed)
type: object
additionalProperties: false
required: [take, item_id]
properties:
  take: {type: string, pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"}
  item_id: {type: string, pattern: "^[a-z]+[0-9]+$"}
  # optional: the prompt text the teleprompter showed (the proposer's duration prior)
  text: {type: string}
