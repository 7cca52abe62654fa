# Face mapping: marker motion onto the face mesh, one job per take, plus one
# assignment figure per speaker and face pattern for the report.


def face_model(speaker):
    face = SPEAKERS[speaker].get("face", {})
    return {
        "mesh": face.get("mesh", "config/face/template.obj"),
        "placement": face.get("placement", "config/face/template_placement.tsv"),
    }


rule facemap_figure:
    input:
        mesh=lambda w: face_model(w.speaker)["mesh"],
        placement=lambda w: face_model(w.speaker)["placement"],
    output:
        report(
            "results/{speaker}/{pattern}/facemap_assignment.png",
            caption="../report/facemap.rst",
            category="Face mapping",
            labels={"speaker": "{speaker}", "pattern": "{pattern}"},
        ),
    log:
        "logs/{speaker}/{pattern}/facemap_figure.log",
    params:
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "corpus-tools facemap --mesh {input.mesh} --placement {input.placement}"
        " --layout {params.layout} --pattern {wildcards.pattern}"
        " --figure {output} > {log} 2>&1"


for _sid, _pattern, _take in TAKES:
    if not has_face(_pattern):
        continue

    rule:
        name:
            f"facemap_{_sid}_{_pattern}_{_take}"
        input:
            reference=f"results/{_sid}/{_pattern}/reference.json",
            markers=item_files(_sid, _pattern, _take, "markers", "parquet"),
            mesh=face_model(_sid)["mesh"],
            placement=face_model(_sid)["placement"],
        output:
            motion=item_files(_sid, _pattern, _take, "face", "parquet"),
            glb=item_files(_sid, _pattern, _take, "face", "glb"),
            records=f"results/{_sid}/{_pattern}/records/{_take}.facemap.json",
        log:
            f"logs/{_sid}/{_pattern}/facemap/{_take}.log",
        params:
            layout=SPEAKERS[_sid]["layout"],
            pattern=_pattern,
            out=f"{DATA}/{_sid}/{_pattern}/face",
            max_error=config["facemap"]["max_error_mm"],
            max_components=config["facemap"]["max_components"],
        threads: 1
        resources:
            mem_mb=3000,
            runtime=60,
        shell:
            "corpus-tools facemap --mesh {input.mesh} --placement {input.placement}"
            " --layout {params.layout} --pattern {params.pattern}"
            " --reference {input.reference} --face-dir {params.out}"
            " --summary {output.records} {input.markers} > {log} 2>&1"
