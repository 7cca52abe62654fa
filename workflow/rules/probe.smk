# One job per take: read the DV, C3D and DAT headers and refuse bad files early.


wildcard_constraints:
    speaker="[A-Za-z0-9]+",
    pattern="|".join(PATTERNS),
    take="[A-Za-z0-9][A-Za-z0-9_.-]*",


rule probe:
    input:
        dv=lambda w: raw_file(w.speaker, w.pattern, w.take, "dv"),
        c3d=lambda w: raw_file(w.speaker, w.pattern, w.take, "c3d"),
        dat=lambda w: raw_file(w.speaker, w.pattern, w.take, "dat"),
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
    output:
        "results/{speaker}/{pattern}/probe/{take}.json",
    log:
        "logs/{speaker}/{pattern}/probe/{take}.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/probe/{take}.tsv"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    shell:
        "corpus-tools probe --take {wildcards.take:q} --pattern {wildcards.pattern:q}"
        " --layout {input.layout:q} --dv {input.dv:q} --c3d {input.c3d:q}"
        " --dat {input.dat:q} --out {output:q} > {log:q} 2>&1"
