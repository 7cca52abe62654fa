# The embedded default: a synthetic raw session, generated where a speaker's config says
# `sample:`, so that `snakemake -c2` on a fresh clone has something to build.


for _sid, _spk in SPEAKERS.items():
    if "sample" not in _spk:
        continue

    rule:
        name:
            f"sample_{_sid}"
        output:
            sample_outputs(_sid),
            script=[f"{_spk['raw']}/{p}/script.tsv" for p in _spk["patterns"]],
            readings=[
                f"{_spk['raw']}/truth/{p}/{t}.tsv"
                for p in _spk["patterns"]
                for t in ("readings", "noises")
            ],
            truth=f"{_spk['raw']}/truth/session.json",
        log:
            f"logs/sample/{_sid}.log",
        benchmark:
            f"results/benchmarks/sample/{_sid}.tsv"
        threads: 1
        resources:
            # measured: 1.44 GB for a full-size pattern (numpy C3D writer)
            mem_mb=2500 if _spk["sample"].get("items") == "all" else 2000,
            runtime=30,
        params:
            out=lambda w, output: Path(output.truth).parent.parent,
            seed=_spk["sample"].get("seed", 2004),
            selection=_spk["sample"].get("items", "sample"),
            patterns=",".join(_spk["patterns"]),
            speaker=_sid,
        shell:
            "corpus-tools sample {params.out:q} --seed {params.seed}"
            " --items {params.selection:q} --patterns {params.patterns:q}"
            " --speaker {params.speaker:q} > {log:q} 2>&1"
