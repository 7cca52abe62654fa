# Head motion removal: a reference pose per speaker and pattern, then one job per take.


rule reference:
    input:
        c3d=lambda w: [
            raw_file(w.speaker, w.pattern, take, "c3d")
            for take in takes_of(w.speaker, w.pattern)
        ],
    output:
        "results/{speaker}/{pattern}/reference.json",
    log:
        "logs/{speaker}/{pattern}/reference.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/reference.tsv"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    params:
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
    shell:
        "corpus-tools reference --layout {params.layout} --pattern {wildcards.pattern}"
        " --speaker {wildcards.speaker} --out {output} {input.c3d} > {log} 2>&1"


for _sid, _pat, _take in TAKES:
    _face_outputs = (
        {"markers": item_files(_sid, _pat, _take, "markers", "parquet")}
        if has_face(_pat)
        else {}
    )

    rule:
        name:
            f"normalize_{_sid}_{_pat}_{_take}"
        input:
            reference=f"results/{_sid}/{_pat}/reference.json",
            clips=item_files(_sid, _pat, _take, "mocap", "c3d"),
        output:
            **_face_outputs,
            headpose=item_files(_sid, _pat, _take, "headpose", "parquet"),
            records=f"results/{_sid}/{_pat}/records/{_take}.normalize.json",
        log:
            f"logs/{_sid}/{_pat}/normalize/{_take}.log",
        benchmark:
            f"results/benchmarks/{_sid}/{_pat}/normalize/{_take}.tsv"
        threads: 1
        resources:
            mem_mb=3000,
            runtime=60,
        params:
            layout=SPEAKERS[_sid]["layout"],
            pattern=_pat,
            speaker=_sid,
            dirs=lambda w, output: (
                f"--markers-dir {Path(output.markers[0]).parent} "
                if "markers" in output.keys()
                else ""
            )
            + f"--headpose-dir {Path(output.headpose[0]).parent}",
            method=config["normalize"]["method"],
            max_gap=config["normalize"]["max_gap_s"],
            min_singular=config["normalize"]["min_singular_mm"],
        shell:
            "corpus-tools normalize --layout {params.layout} --pattern {params.pattern}"
            " --speaker {params.speaker} --reference {input.reference} {params.dirs}"
            " --method {params.method} --max-gap-s {params.max_gap}"
            " --min-singular-mm {params.min_singular} --summary {output.records}"
            " {input.clips} > {log} 2>&1"
