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


for _sid, _pat, _take in TAKES:

    rule:
        name:
            f"segment_{_sid}_{_pat}_{_take}"
        input:
            # Each take job plans its own take (validating the whole cut list) and
            # depends on no other take: the cut table is ancient (its mtime ignored) and
            # the take's own cut rows are a param, so changing one cut re-runs only its
            # take; the same for the inventory rows of the take's items. The cut table is
            # an ordinary input (take_cut_table): another job may write it.
            # The pattern's plan job still checks coverage and writes plan.json for QC.
            cuts=ancient(take_cut_table(_sid, _pat, _take)),
            inventory=ancient(config["inventory"]),
            probe=f"results/{_sid}/{_pat}/probe/{_take}.json",
            sync=f"results/{_sid}/{_pat}/sync/{_take}.json",
            takes=f"{raw_dir(_sid, _pat)}/takes.tsv",
            dv=raw_file(_sid, _pat, _take, "dv"),
            c3d=raw_file(_sid, _pat, _take, "c3d"),
            dat=raw_file(_sid, _pat, _take, "dat"),
        output:
            **{
                kind: directory(path)
                for kind, path in take_kind_dirs(_sid, _pat, _take, "segment").items()
            },
            # the record (what normalize, facemap, proxy, qc_take and the release read)
            # lists the take's utterances; the clips go into the take's own directories
            # (one directory() output per kind: a few DAG paths per take, not per clip)
            records=take_record(_sid, _pat, _take, "segment"),
        log:
            f"logs/{_sid}/{_pat}/segment/{_take}.log",
        benchmark:
            f"results/benchmarks/{_sid}/{_pat}/segment/{_take}.tsv"
        threads: 1
        resources:
            mem_mb=500,
            runtime=60,
        params:
            # unchanged utterances are linked from here (a cache, not an output)
            reuse=reuse_dir(_sid, _pat, _take, "segment"),
            take=_take,
            cuts=take_cuts(_sid, _pat, _take),
            inventory=take_inventory(_sid, _pat, _take),
            speaker=_sid,
            pattern=_pat,
            raw=lambda w, input: Path(input.takes).parent,
            out=lambda w, output: Path(output.video).parent,
        shell:
            "corpus-tools segment --plan-take --take {params.take:q}"
            " --speaker {params.speaker:q} --pattern {params.pattern:q}"
            " --cuts {input.cuts:q} --inventory {input.inventory:q}"
            " --probe {input.probe:q} --sync {input.sync:q} --raw-dir {params.raw:q}"
            " --out-dir {params.out:q} --records {output.records:q} --reuse-dir {params.reuse:q} > {log:q} 2>&1"
