$schema: "https://json-schema.org/draft/2020-12/schema"
description: one row of config/inventory.tsv
type: object
additionalProperties: false
required: [item_id, category, subset]
properties:
  item_id: {type: string, pattern: "^[a-z]+[0-9]+$"}
  category: {enum: [sentence, word, syllable, digit_alpha]}
  subset: {type: string}
