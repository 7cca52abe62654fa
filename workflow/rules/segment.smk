# Plan (one job per pattern) and segment (one job per take): per-utterance video,
# audio and mocap clips that start at the same instant and last the same time.


rule plan:
    input:
        takes=lambda w: f"{raw_dir(w.speaker, w.pattern)}/takes.tsv",
        cuts=lambda w: f"{raw_dir(w.speaker, w.pattern)}/cuts.tsv",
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
        coverage=report(
            "results/{speaker}/{pattern}/coverage.tsv",
            caption="../report/coverage.rst",
            category="Coverage",
            labels={"speaker": "{speaker}", "pattern": "{pattern}"},
        ),
    log:
        "logs/{speaker}/{pattern}/plan.log",
    params:
        raw=lambda w: raw_dir(w.speaker, w.pattern),
        coverage=lambda w: SPEAKERS[w.speaker].get("coverage", "error"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "corpus-tools plan --raw-dir {params.raw} --speaker {wildcards.speaker}"
        " --pattern {wildcards.pattern} --inventory {input.inventory}"
        " --probe {input.probes} --sync {input.syncs} --coverage {params.coverage}"
        " --out {output.plan} --coverage-out {output.coverage} > {log} 2>&1"


for _sid, _pattern, _take in TAKES:

    rule:
        name:
            f"segment_{_sid}_{_pattern}_{_take}"
        input:
            plan=f"results/{_sid}/{_pattern}/plan.json",
            dv=raw_file(_sid, _pattern, _take, "dv"),
            c3d=raw_file(_sid, _pattern, _take, "c3d"),
            dat=raw_file(_sid, _pattern, _take, "dat"),
        output:
            video=item_files(_sid, _pattern, _take, "video", "dv"),
            audio=item_files(_sid, _pattern, _take, "audio", "wav"),
            mocap=item_files(_sid, _pattern, _take, "mocap", "c3d"),
            records=f"results/{_sid}/{_pattern}/records/{_take}.segment.json",
        log:
            f"logs/{_sid}/{_pattern}/segment/{_take}.log",
        params:
            take=_take,
            raw=raw_dir(_sid, _pattern),
            out=f"{DATA}/{_sid}/{_pattern}",
        threads: 1
        resources:
            mem_mb=2000,
            runtime=60,
        shell:
            "corpus-tools segment --plan {input.plan} --take {params.take}"
            " --raw-dir {params.raw} --out-dir {params.out}"
            " --records {output.records} > {log} 2>&1"
