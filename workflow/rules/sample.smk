# The embedded default: a synthetic raw session, generated where a speaker's config says
# `sample:`, so that `snakemake -c2` on a fresh clone has something to build.


def sample_outputs(sid):
    spk = SPEAKERS[sid]
    files = [f"{spk['raw']}/truth/sync.tsv", f"{spk['raw']}/truth/session.json"]
    for pattern, takes in SESSION[sid].items():
        base = f"{spk['raw']}/{pattern}"
        files += [f"{base}/takes.tsv", f"{base}/cuts.tsv"]
        for take, row in takes.items():
            files += [f"{base}/{row['dv']}", f"{base}/{row['c3d']}"]
            files.append(f"{base}/{row['dat']}")
    return sorted(set(files))


for _sid, _spk in SPEAKERS.items():
    if "sample" not in _spk:
        continue

    rule:
        name:
            f"sample_{_sid}"
        output:
            sample_outputs(_sid),
        log:
            f"logs/sample/{_sid}.log",
        params:
            out=_spk["raw"],
            seed=_spk["sample"].get("seed", 2004),
            items=_spk["sample"].get("items", "sample"),
            patterns=",".join(_spk["patterns"]),
            speaker=_sid,
        threads: 1
        resources:
            mem_mb=2000,
            runtime=30,
        shell:
            "corpus-tools sample {params.out} --seed {params.seed} --items {params.items}"
            " --patterns {params.patterns} --speaker {params.speaker} --replace > {log} 2>&1"
