# The viewer: one self-contained HTML page per speaker and pattern with a face (video
# with sound, face clip, head-frame markers on one time cursor), written by
# `corpus-tools view` from the release itself once it is made, so it shows exactly what
# the release holds. The report carries the pages (category "Viewer"; they are also
# under results/viewer/); the release stays the archive of record without them.


rule viewer:
    input:
        release_receipt(),
    output:
        report(
            "results/viewer/{speaker}-{pattern}.html",
            caption="../report/viewer.rst",
            category="Viewer",
            labels={"speaker": "{speaker}", "pattern": "{pattern}"},
        ),
        files=directory("results/viewer/{speaker}-{pattern}_files"),
    log:
        "logs/viewer/{speaker}-{pattern}.log",
    benchmark:
        "results/benchmarks/viewer/{speaker}-{pattern}.tsv"
    wildcard_constraints:
        speaker="[^-/]+",
        pattern="[^-/]+",
    threads: 1
    resources:
        mem_mb=1500,
        runtime=30,
    params:
        release=f"{config['corpus'].get('root', 'corpus')}/{RELEASE_NAME}",
        out=lambda w, output: Path(output[0]).parent,
        embed_max_mb=config["viewer"]["embed_max_mb"],
        # a linked page's unchanged utterances are linked from here (a cache)
        reuse="results/reuse/viewer",
    shell:
        "corpus-tools view {params.release:q} --out {params.out:q}"
        " --speaker {wildcards.speaker:q} --pattern {wildcards.pattern:q}"
        " --embed-max-mb {params.embed_max_mb} --reuse-dir {params.reuse:q}"
        " > {log:q} 2>&1"
        " && mkdir -p {output.files:q}"
