# One job per take: offset and clock drift of the DAT tape against the DV clock.


rule sync:
    input:
        probe="results/{speaker}/{pattern}/probe/{take}.json",
        dv=lambda w: raw_file(w.speaker, w.pattern, w.take, "dv"),
        dat=lambda w: raw_file(w.speaker, w.pattern, w.take, "dat"),
    output:
        json="results/{speaker}/{pattern}/sync/{take}.json",
        figure=report(
            "results/{speaker}/{pattern}/sync/{take}.png",
            caption="../report/sync.rst",
            category="Sync",
            subcategory="{speaker} {pattern}",
            labels={"take": "{take}"},
        ),
    log:
        "logs/{speaker}/{pattern}/sync/{take}.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/sync/{take}.tsv"
    threads: 1
    resources:
        mem_mb=600,
        runtime=30,
    params:
        window=config["sync"]["window_s"],
        hop=config["sync"]["hop_s"],
        max_residual=config["sync"]["max_residual_ms"],
        min_windows=config["sync"]["min_windows"],
        delay=lambda w: SPEAKERS[w.speaker].get("acoustic_delay_s", 0.0),
    shell:
        "corpus-tools sync {input.dv:q} {input.dat:q} --take {wildcards.take:q}"
        " --window-s {params.window} --hop-s {params.hop}"
        " --max-residual-ms {params.max_residual} --min-windows {params.min_windows}"
        " --acoustic-delay-s {params.delay}"
        " --out {output.json:q} --figure {output.figure:q} > {log:q} 2>&1"


# One job per DAT tape: one drift over its takes' syncs; a take that disagrees is flagged.
rule fit_tape_drift:
    input:
        syncs=lambda w: tape_syncs(w.speaker, w.pattern, w.tape),
    output:
        "results/{speaker}/{pattern}/sync/tape/{tape}.json",
    log:
        "logs/{speaker}/{pattern}/sync/tape/{tape}.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/sync/tape/{tape}.tsv"
    wildcard_constraints:
        tape="[A-Za-z0-9][A-Za-z0-9_.-]*",
    threads: 1
    resources:
        mem_mb=500,
        runtime=10,
    params:
        window=config["sync"]["window_s"],
    shell:
        "corpus-tools tape-drift {input.syncs:q} --window-s {params.window}"
        " --out {output:q} > {log:q} 2>&1"
