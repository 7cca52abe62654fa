# Plan (one job per pattern) and segment (one job per take): per-utterance video,
# audio and mocap clips that start at the same instant and last the same time.


rule plan:
    input:
        takes=lambda w: f"{raw_dir(w.speaker, w.pattern)}/takes.tsv",
        # each take's rows from its own table (reviewed list, raw cuts.tsv, proposals)
        cuts="results/{speaker}/{pattern}/cuts.tsv",
        inventory=config["inventory"],
        probes=lambda w: expand(
            "results/{{speaker}}/{{pattern}}/probe/{take}.json",
            take=takes_of(w.speaker, w.pattern),
        ),
        syncs=lambda w: expand(
            "results/{{speaker}}/{{pattern}}/sync/{take}.json",
            take=takes_of(w.speaker, w.pattern),
        ),
    output:
        plan="results/{speaker}/{pattern}/plan.json",
        coverage="results/{speaker}/{pattern}/coverage.tsv",
    log:
        "logs/{speaker}/{pattern}/plan.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/plan.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        raw=lambda w, input: Path(input.takes).parent,
        coverage=lambda w: SPEAKERS[w.speaker].get("coverage", "error"),
    shell:
        "corpus-tools plan --raw-dir {params.raw:q} --speaker {wildcards.speaker:q}"
        " --pattern {wildcards.pattern:q} --cuts {input.cuts:q}"
        " --inventory {input.inventory:q} --probe {input.probes:q} --sync {input.syncs:q} --coverage {params.coverage:q}"
        " --out {output.plan:q} --coverage-out {output.coverage:q} > {log:q} 2>&1"


# One job per take ({speaker}/{pattern}/{take}: the constraints in probe.smk).
rule segment:
    input:
        # Each take job plans its own take (validating the whole cut list) and depends
        # on no other take: the cut table is ancient (its mtime ignored) and the take's
        # own cut rows are a param, so changing one cut re-runs only its take; the same
        # for the inventory rows of the take's items. The cut table is an ordinary input
        # (take_cut_table): another job may write it. The pattern's plan job still
        # checks coverage and writes plan.json for QC.
        cuts=lambda w: ancient(take_cut_table(w.speaker, w.pattern, w.take)),
        inventory=ancient(config["inventory"]),
        probe="results/{speaker}/{pattern}/probe/{take}.json",
        sync="results/{speaker}/{pattern}/sync/{take}.json",
        takes=lambda w: f"{raw_dir(w.speaker, w.pattern)}/takes.tsv",
        dv=lambda w: raw_file(w.speaker, w.pattern, w.take, "dv"),
        c3d=lambda w: raw_file(w.speaker, w.pattern, w.take, "c3d"),
        dat=lambda w: raw_file(w.speaker, w.pattern, w.take, "dat"),
    output:
        # the record (what normalize, facemap, proxy, qc_take and the release read)
        # lists the take's utterances; the clips go into the take's own directories
        # (one directory() output per kind: a few DAG paths per take, not per clip)
        records=take_record("{speaker}", "{pattern}", "{take}", "segment"),
        mocap=directory(take_kind_path("mocap")),
        video=directory(take_kind_path("video")),
        audio=directory(take_kind_path("audio")),
    log:
        "logs/{speaker}/{pattern}/segment/{take}.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/segment/{take}.tsv"
    threads: 1
    resources:
        mem_mb=500,
        runtime=60,
    params:
        # unchanged utterances are linked from here (a cache, not an output)
        reuse=reuse_dir("{speaker}", "{pattern}", "{take}", "segment"),
        take="{take}",
        cuts=lambda w: take_cuts(w.speaker, w.pattern, w.take),
        inventory=lambda w: take_inventory(w.speaker, w.pattern, w.take),
        speaker="{speaker}",
        pattern="{pattern}",
        raw=lambda w, input: Path(input.takes).parent,
        out=lambda w, output: Path(output.video).parent,
    shell:
        "corpus-tools segment --plan-take --take {params.take:q}"
        " --speaker {params.speaker:q} --pattern {params.pattern:q}"
        " --cuts {input.cuts:q} --inventory {input.inventory:q}"
        " --probe {input.probe:q} --sync {input.sync:q} --raw-dir {params.raw:q}"
        " --out-dir {params.out:q} --records {output.records:q} --reuse-dir {params.reuse:q} > {log:q} 2>&1"
