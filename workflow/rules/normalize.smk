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


# One job per take; the forehead pattern (no face markers) writes head poses only.
rule normalize:
    input:
        reference="results/{speaker}/{pattern}/reference.json",
        # the segment record lists the take's clips (in cut order) in its mocap dir
        segment=take_record("{speaker}", "{pattern}", "{take}", "segment"),
        clips=take_kind_path("mocap"),
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
    output:
        records=take_record("{speaker}", "{pattern}", "{take}", "normalize"),
        markers=directory(take_kind_path("markers")),
        headpose=directory(take_kind_path("headpose")),
    log:
        "logs/{speaker}/{pattern}/normalize/{take}.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/normalize/{take}.tsv"
    wildcard_constraints:
        pattern=FACE_PATTERNS,
    threads: 1
    resources:
        mem_mb=3000,
        runtime=60,
    params:
        # unchanged utterances are linked from here (a cache, not an output)
        reuse=reuse_dir("{speaker}", "{pattern}", "{take}", "normalize"),
        pattern="{pattern}",
        speaker="{speaker}",
        markers=lambda w: flag(
            "--markers-dir",
            take_kind_dirs(w.speaker, w.pattern, w.take, "normalize").get("markers"),
        ),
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
        " {params.markers} --headpose-dir {output.headpose:q}"
        " --method {params.method:q} --max-gap-s {params.max_gap}"
        " --min-singular-mm {params.min_singular} --pose-smooth-s {params.smooth}"
        " {params.limits} --summary {output.records:q}"
        " --segment-records {input.segment:q} --clips-dir {input.clips:q}"
        " --reuse-dir {params.reuse:q} > {log:q} 2>&1"


use rule normalize as normalize_head with:
    output:
        records=take_record("{speaker}", "{pattern}", "{take}", "normalize"),
        headpose=directory(take_kind_path("headpose")),
    wildcard_constraints:
        pattern=HEAD_PATTERNS,
