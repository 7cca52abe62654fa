# The release: a BagIt bag with the utterance index, checksummed manifests and a
# version record under manifests/. The release directory is managed by corpus-tools
# (identical content: no-op; different content under a released version: refused), so
# the rule's declared output is a receipt under results/, never the release itself.


def report_figures():
    figures = []
    for sid, pattern, take in TAKES:
        figures.append(f"results/{sid}/{pattern}/sync/{take}.png")
    for sid, patterns in SESSION.items():
        for pattern in patterns:
            figures.append(f"results/{sid}/{pattern}/coverage.tsv")
            if has_face(pattern):
                figures.append(f"results/{sid}/{pattern}/facemap_assignment.png")
    return figures


rule release:
    input:
        payload=payload_files(),
        records=record_files(),
        figures=report_figures(),
    output:
        release_receipt(),
    log:
        f"logs/release/{RELEASE_NAME}.log",
    params:
        name=config["corpus"]["name"],
        version=config["corpus"]["version"],
        root=config["corpus"].get("root", "corpus"),
        texts=f"--texts {config['texts']}" if config.get("texts") else "",
        date=(
            f"--date {config['corpus']['date']}" if config["corpus"].get("date") else ""
        ),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    shell:
        "corpus-tools release --staging {DATA} --records {input.records}"
        " --corpus-root {params.root} --name {params.name} --version {params.version}"
        " --manifests-dir manifests {params.texts} {params.date}"
        " --receipt {output} > {log} 2>&1"
