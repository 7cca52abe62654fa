"""Cut proposals: a take's cut list from its recording (rule ``propose_*``).

Read first: :func:`.take.propose_take` (its module lists the steps and their modules:
``audio``, ``lips``, ``detect``, ``classify``, ``utterances``, ``match``, ``bounds``).
``script`` reads ``script.tsv``, ``table`` owns ``cuts.proposed.tsv``, ``cutsource``
says which table a take is cut from, ``review`` makes the reviewed list and the review
table; ``figure`` draws the review figure (imports matplotlib: not imported here).
"""
