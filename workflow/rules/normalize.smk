# Head motion removal: a reference pose per speaker and pattern, then one job per take.


rule reference:
    input:
        c3d=lambda w: [
            raw_file(w.speaker, w.pattern, take, "c3d")
            for take in takes_of(w.speaker, w.pattern)
        ],
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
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
        frame=lambda w: flag(
            "--frame", SPEAKERS[w.speaker].get("reference_frame", {}).get(w.pattern)
        ),
        min_singular=config["normalize"]["min_singular_mm"],
    shell:
        "corpus-tools reference --layout {input.layout:q} --pattern {wildcards.pattern:q}"
        " --speaker {wildcards.speaker:q} {params.frame}"
        " --min-singular-mm {params.min_singular} --out {output:q} {input.c3d:q}"
        " > {log:q} 2>&1"


for _sid, _pat, _take in TAKES:
    # records first, then facemap's inputs (see segment.smk: producer lookup)
    _outputs = {"records": f"results/{_sid}/{_pat}/records/{_take}.normalize.json"}
    if has_face(_pat):
        _outputs["markers"] = item_files(_sid, _pat, _take, "markers", "parquet")
    _outputs["headpose"] = item_files(_sid, _pat, _take, "headpose", "parquet")

    rule:
        name:
            f"normalize_{_sid}_{_pat}_{_take}"
        input:
            reference=f"results/{_sid}/{_pat}/reference.json",
            clips=item_files(_sid, _pat, _take, "mocap", "c3d"),
            layout=SPEAKERS[_sid]["layout"],
        output:
            **_outputs,
        log:
            f"logs/{_sid}/{_pat}/normalize/{_take}.log",
        benchmark:
            f"results/benchmarks/{_sid}/{_pat}/normalize/{_take}.tsv"
        threads: 1
        resources:
            mem_mb=3000,
            runtime=60,
        params:
            pattern=_pat,
            speaker=_sid,
            markers=lambda w, output: flag(
                "--markers-dir",
                Path(output.markers[0]).parent if "markers" in output.keys() else None,
            ),
            headpose=lambda w, output: Path(output.headpose[0]).parent,
            method=config["normalize"]["method"],
            max_gap=config["normalize"]["max_gap_s"],
            min_singular=config["normalize"]["min_singular_mm"],
            smooth=config["normalize"]["pose_smooth_s"],
            limits=" ".join(
                f
                for f in (
                    flag("--min-refs", config["normalize"].get("min_refs")),
                    flag("--max-rms-mm", config["normalize"].get("max_rms_mm")),
                )
                if f
            ),
        shell:
            "corpus-tools normalize --layout {input.layout:q} --pattern {params.pattern:q}"
            " --speaker {params.speaker:q} --reference {input.reference:q}"
            " {params.markers} --headpose-dir {params.headpose:q}"
            " --method {params.method:q} --max-gap-s {params.max_gap}"
            " --min-singular-mm {params.min_singular} --pose-smooth-s {params.smooth}"
            " {params.limits} --summary {output.records:q} {input.clips:q} > {log:q} 2>&1"
