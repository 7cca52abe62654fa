# Face mapping: marker motion onto the face mesh, one job per take, plus one
# assignment figure per speaker and face pattern for the report.


rule facemap_figure:
    input:
        mesh=lambda w: face_model(w.speaker)["mesh"],
        placement=lambda w: face_model(w.speaker)["placement"],
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
    output:
        report(
            "results/{speaker}/{pattern}/facemap_assignment.png",
            caption="../report/facemap.rst",
            category="Face mapping",
            labels={"speaker": "{speaker}", "pattern": "{pattern}"},
        ),
    log:
        "logs/{speaker}/{pattern}/facemap_figure.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/facemap_figure.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "corpus-tools facemap --mesh {input.mesh:q} --placement {input.placement:q}"
        " --layout {input.layout:q} --pattern {wildcards.pattern:q}"
        " --figure {output:q} > {log:q} 2>&1"


# One job per take of a face pattern.
rule facemap:
    input:
        reference="results/{speaker}/{pattern}/reference.json",
        # the segment record lists the take's items; normalize wrote their markers
        segment=take_record("{speaker}", "{pattern}", "{take}", "segment"),
        markers=take_kind_path("markers"),
        mesh=lambda w: face_model(w.speaker)["mesh"],
        placement=lambda w: face_model(w.speaker)["placement"],
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
    output:
        records=take_record("{speaker}", "{pattern}", "{take}", "facemap"),
        face=directory(take_kind_path("face")),
    log:
        "logs/{speaker}/{pattern}/facemap/{take}.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/facemap/{take}.tsv"
    wildcard_constraints:
        pattern=FACE_PATTERNS,
    # this process and one worker map utterances (same bytes as one process): a lone
    # take job, e.g. after one changed cut, uses both cores; in a full -c2 build it
    # changes little
    threads: 2
    resources:
        mem_mb=1200,
        runtime=60,
    params:
        # unchanged utterances are linked from here (a cache, not an output)
        reuse=reuse_dir("{speaker}", "{pattern}", "{take}", "facemap"),
        pattern="{pattern}",
        max_error=config["facemap"]["max_error_mm"],
        max_components=config["facemap"]["max_components"],
    shell:
        "corpus-tools facemap --mesh {input.mesh:q} --placement {input.placement:q}"
        " --layout {input.layout:q} --pattern {params.pattern:q}"
        " --reference {input.reference:q} --face-dir {output.face:q}"
        " --max-error-mm {params.max_error} --max-components {params.max_components}"
        " --jobs {threads} --summary {output.records:q}"
        " --segment-records {input.segment:q} --markers-dir {input.markers:q}"
        " --reuse-dir {params.reuse:q} > {log:q} 2>&1"
