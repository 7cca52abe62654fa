# QC for `snakemake --report`: one job per take reads the take's per-utterance products
# once and writes a small summary (gap counts per region, head motion); one job per
# speaker and pattern merges them with the take records and syncs into HTML tables and
# PNG figures (reading the products of the one utterance its figures show).


rule qc_take:
    input:
        # the records list the take's utterances; their clips, head poses and
        # markers are in the take's directories
        records=lambda w: qc_take_record_files(w.speaker, w.pattern, w.take),
        dirs=lambda w: qc_take_dirs(w.speaker, w.pattern, w.take),
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
    output:
        "results/{speaker}/{pattern}/qc/takes/{take}.json",
    log:
        "logs/{speaker}/{pattern}/qc_take/{take}.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/qc_take/{take}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=30,
    params:
        speaker="{speaker}",
        pattern="{pattern}",
        take="{take}",
        data=lambda w, input: Path(input.dirs[0]).parent,
    shell:
        "corpus-tools qc-take --speaker {params.speaker:q} --pattern {params.pattern:q}"
        " --take {params.take:q} --layout {input.layout:q} --records {input.records:q}"
        " --data-dir {params.data:q} --out {output:q} > {log:q} 2>&1"


rule qc:
    input:
        records=lambda w: qc_record_files(w.speaker, w.pattern),
        # the figures read one utterance's products from its take's directories
        dirs=lambda w: [
            path
            for take in takes_of(w.speaker, w.pattern)
            for path in qc_take_dirs(w.speaker, w.pattern, take)
        ],
        syncs=lambda w: expand(
            "results/{{speaker}}/{{pattern}}/sync/{take}.json",
            take=takes_of(w.speaker, w.pattern),
        ),
        tapes=lambda w: expand(
            "results/{{speaker}}/{{pattern}}/sync/tape/{tape}.json",
            tape=tapes_of(w.speaker, w.pattern),
        ),
        coverage="results/{speaker}/{pattern}/coverage.tsv",
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
        summaries=lambda w: expand(
            "results/{{speaker}}/{{pattern}}/qc/takes/{take}.json",
            take=takes_of(w.speaker, w.pattern),
        ),
    output:
        coverage=report(
            "results/{speaker}/{pattern}/qc/coverage.html",
            caption="../report/qc_coverage.rst",
            category="Coverage",
            labels={"speaker": "{speaker}", "pattern": "{pattern}", "view": "table"},
        ),
        sync=report(
            "results/{speaker}/{pattern}/qc/sync.html",
            caption="../report/qc_sync.rst",
            category="Sync",
            subcategory="{speaker} {pattern}",
            labels={"take": "all takes (table)"},
        ),
        normalization=report(
            "results/{speaker}/{pattern}/qc/normalization.html",
            caption="../report/qc_normalization.rst",
            category="Normalization",
            subcategory="{speaker} {pattern}",
            labels={"view": "per-utterance table"},
        ),
        residuals=report(
            "results/{speaker}/{pattern}/qc/residuals.png",
            caption="../report/qc_residuals.rst",
            category="Normalization",
            subcategory="{speaker} {pattern}",
            labels={"view": "residuals per utterance"},
        ),
        headpose=report(
            "results/{speaker}/{pattern}/qc/headpose.png",
            caption="../report/qc_headpose.rst",
            category="Normalization",
            subcategory="{speaker} {pattern}",
            labels={"view": "head pose"},
        ),
        trajectories=report(
            "results/{speaker}/{pattern}/qc/trajectories.png",
            caption="../report/qc_trajectories.rst",
            category="Normalization",
            subcategory="{speaker} {pattern}",
            labels={"view": "trajectories before/after"},
        ),
        gaps=report(
            "results/{speaker}/{pattern}/qc/gaps.html",
            caption="../report/qc_gaps_table.rst",
            category="Gaps",
            subcategory="{speaker} {pattern}",
            labels={"view": "table per region"},
        ),
        gaps_figure=report(
            "results/{speaker}/{pattern}/qc/gaps.png",
            caption="../report/qc_gaps.rst",
            category="Gaps",
            subcategory="{speaker} {pattern}",
            labels={"view": "figure per region"},
        ),
    log:
        "logs/{speaker}/{pattern}/qc.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/qc.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        data=lambda w, input: Path(input.dirs[0]).parent.parent,
        out=lambda w, output: Path(output.sync).parent,
        max_gap=config["normalize"]["max_gap_s"],
    shell:
        "corpus-tools qc --speaker {wildcards.speaker:q} --pattern {wildcards.pattern:q}"
        " --layout {input.layout:q} --records {input.records:q} --sync {input.syncs:q}"
        " --tape-fits {input.tapes:q}"
        " --coverage {input.coverage:q} --take-summaries {input.summaries:q}"
        " --takes-dir {params.data:q}"
        " --max-gap-s {params.max_gap} --out-dir {params.out:q} > {log:q} 2>&1"
