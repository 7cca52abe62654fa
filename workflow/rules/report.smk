# QC for `snakemake --report`: one job per speaker and pattern reads the take records,
# syncs and per-utterance products and writes HTML tables and PNG figures.


rule qc:
    input:
        records=lambda w: qc_record_files(w.speaker, w.pattern),
        syncs=lambda w: expand(
            "results/{{speaker}}/{{pattern}}/sync/{take}.json",
            take=takes_of(w.speaker, w.pattern),
        ),
        coverage="results/{speaker}/{pattern}/coverage.tsv",
        clips=lambda w: pattern_files(w.speaker, w.pattern, "mocap", "c3d"),
        headpose=lambda w: pattern_files(w.speaker, w.pattern, "headpose", "parquet"),
        markers=lambda w: (
            pattern_files(w.speaker, w.pattern, "markers", "parquet")
            if has_face(w.pattern)
            else []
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
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
        data=lambda w, input: Path(input.headpose[0]).parents[1],
        out=lambda w, output: Path(output.sync).parent,
        max_gap=config["normalize"]["max_gap_s"],
    shell:
        "corpus-tools qc --speaker {wildcards.speaker} --pattern {wildcards.pattern}"
        " --layout {params.layout} --records {input.records} --sync {input.syncs}"
        " --coverage {input.coverage} --data-dir {params.data}"
        " --max-gap-s {params.max_gap} --out-dir {params.out} > {log} 2>&1"
