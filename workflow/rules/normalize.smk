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
    params:
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    shell:
        "corpus-tools reference --layout {params.layout} --pattern {wildcards.pattern}"
        " --speaker {wildcards.speaker} --out {output} {input.c3d} > {log} 2>&1"


for _sid, _pattern, _take in TAKES:
    _face_outputs = (
        {"markers": item_files(_sid, _pattern, _take, "markers", "parquet")}
        if has_face(_pattern)
        else {}
    )

    rule:
        name:
            f"normalize_{_sid}_{_pattern}_{_take}"
        input:
            reference=f"results/{_sid}/{_pattern}/reference.json",
            clips=item_files(_sid, _pattern, _take, "mocap", "c3d"),
        output:
            headpose=item_files(_sid, _pattern, _take, "headpose", "parquet"),
            records=f"results/{_sid}/{_pattern}/records/{_take}.normalize.json",
            **_face_outputs,
        log:
            f"logs/{_sid}/{_pattern}/normalize/{_take}.log",
        params:
            layout=SPEAKERS[_sid]["layout"],
            pattern=_pattern,
            speaker=_sid,
            dirs=(
                f"--markers-dir {DATA}/{_sid}/{_pattern}/markers "
                if has_face(_pattern)
                else ""
            )
            + f"--headpose-dir {DATA}/{_sid}/{_pattern}/headpose",
            method=config["normalize"]["method"],
            max_gap=config["normalize"]["max_gap_s"],
            min_singular=config["normalize"]["min_singular_mm"],
        threads: 1
        resources:
            mem_mb=3000,
            runtime=60,
        shell:
            "corpus-tools normalize --layout {params.layout} --pattern {params.pattern}"
            " --speaker {params.speaker} --reference {input.reference} {params.dirs}"
            " --method {params.method} --max-gap-s {params.max_gap}"
            " --min-singular-mm {params.min_singular} --summary {output.records}"
            " {input.clips} > {log} 2>&1"
