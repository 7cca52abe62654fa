# The release: a BagIt bag with the utterance index, checksummed manifests and a
# version record under manifests/. The release directory is managed by corpus-tools
# (identical content: no-op; different content under a released version: refused), so
# the rule's declared output is a receipt under results/, never the release itself.


rule release:
    input:
        # The take records (one entry per utterance) and the take directories the
        # payload is linked from: a few declared paths per take, not ~7 per utterance
        records=record_files(),
        take_dirs=all_take_dirs(),
        figures=report_figures(),
        # optional prompt texts: an input, so a corrected text re-runs the release
        texts=[config["texts"]] if config.get("texts") else [],
        # marker layouts: the dataset card's marker map
        layouts=sorted({spk["layout"] for spk in SPEAKERS.values()}),
    output:
        release_receipt(),
    log:
        f"logs/release/{RELEASE_NAME}.log",
    benchmark:
        f"results/benchmarks/release/{RELEASE_NAME}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    params:
        # file hashes reused when inode, size and mtime are unchanged (a cache, not an
        # output: an incremental rebuild re-hashes only the files its jobs rewrote)
        digests="results/release/digests.tsv",
        # the take jobs' digests of the files they wrote (hashed while in the page
        # cache; caches too, trusted only for the same inode, size and mtime)
        seeds=take_digest_tables(),
        name=config["corpus"]["name"],
        version=config["corpus"]["version"],
        root=config["corpus"].get("root", "corpus"),
        texts=lambda w, input: flag("--texts", input.texts),
        date=flag("--date", config["corpus"].get("date")),
        # the dataset card and croissant.json: description, licence, citation (config),
        # already shell-quoted
        describe=describe_args(),
    shell:
        "corpus-tools release --take-dirs {input.take_dirs:q} --records {input.records:q}"
        " --corpus-root {params.root:q} --name {params.name:q}"
        " --version {params.version:q} --manifests-dir manifests {params.texts}"
        " {params.date} --digest-cache {params.digests:q} {params.describe}"
        " --receipt {output:q} --digest-seeds {params.seeds:q} > {log:q} 2>&1"
