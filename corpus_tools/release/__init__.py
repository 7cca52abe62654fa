"""The versioned release: utterance index, BagIt bag, manifests and version record.

Read first: :func:`.assemble.assemble_release`. ``index`` merges take records into
``utterances.parquet``; ``manifest`` hashes and diffs; ``bag`` writes and verifies the
bag; ``digest_cache`` keeps digests of unchanged files between releases.
"""
