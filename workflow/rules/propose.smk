# Cut proposals: one job per take whose cuts no reviewed list and no raw cuts.tsv gives
# (common.smk chooses the source at parse time), after its sync; the take's segment job
# reads the proposed cuts.tsv. Per pattern: the merged cut list (what plan and coverage
# read) and, with proposals, the review table of the report.


for _sid, _pat, _take in TAKES:
    if cut_source(_sid, _pat, _take) != "proposed":
        continue

    rule:
        name:
            f"propose_{_sid}_{_pat}_{_take}"
        input:
            probe=f"results/{_sid}/{_pat}/probe/{_take}.json",
            sync=f"results/{_sid}/{_pat}/sync/{_take}.json",
            takes=f"{raw_dir(_sid, _pat)}/takes.tsv",
            script=f"{raw_dir(_sid, _pat)}/script.tsv",
            inventory=config["inventory"],
            layout=SPEAKERS[_sid]["layout"],
            dat=raw_file(_sid, _pat, _take, "dat"),
            c3d=raw_file(_sid, _pat, _take, "c3d"),
            texts=[config["texts"]] if config.get("texts") else [],
        output:
            # the plain cut table first: what the segment job asks for
            cuts=f"{proposed_dir(_sid, _pat)}/{_take}.cuts.tsv",
            proposed=f"{proposed_dir(_sid, _pat)}/{_take}.cuts.proposed.tsv",
            record=take_record(_sid, _pat, _take, "cuts"),
            figure=report(
                f"{proposed_dir(_sid, _pat)}/{_take}.png",
                caption="../report/propose.rst",
                category="Cut proposals",
                subcategory=f"{_sid} {_pat}",
                labels={"take": _take, "view": "review figure"},
            ),
        log:
            f"logs/{_sid}/{_pat}/propose/{_take}.log",
        benchmark:
            f"results/benchmarks/{_sid}/{_pat}/propose/{_take}.tsv"
        threads: 1
        resources:
            mem_mb=800,
            runtime=30,
        params:
            take=_take,
            speaker=_sid,
            pattern=_pat,
            raw=raw_dir(_sid, _pat),
            pre=propose_settings(_sid)["pre_roll_s"],
            post=propose_settings(_sid)["post_roll_s"],
            texts=lambda w, input: flag("--texts", input.texts),
        shell:
            "corpus-tools propose-cuts --take {params.take:q} --pattern {params.pattern:q}"
            " --speaker {params.speaker:q} --raw-dir {params.raw:q}"
            " --script {input.script:q} --inventory {input.inventory:q}"
            " --layout {input.layout:q} --probe {input.probe:q} --sync {input.sync:q}"
            " --pre-roll-s {params.pre} --post-roll-s {params.post} {params.texts}"
            " --out {output.proposed:q} --cuts-out {output.cuts:q}"
            " --record {output.record:q} --figure {output.figure:q} > {log:q} 2>&1"


rule cut_list:
    input:
        tables=lambda w: sorted(
            {
                take_cut_table(w.speaker, w.pattern, t)
                for t in cut_takes(w.speaker, w.pattern)
            }
        ),
    output:
        "results/{speaker}/{pattern}/cuts.tsv",
    log:
        "logs/{speaker}/{pattern}/cut_list.log",
    threads: 1
    resources:
        mem_mb=300,
        runtime=5,
    params:
        sources=lambda w: " ".join(
            flag("--source", f"{t}={take_cut_table(w.speaker, w.pattern, t)}")
            for t in cut_takes(w.speaker, w.pattern)
        ),
    shell:
        "corpus-tools merge-cuts {params.sources} --out {output:q} > {log:q} 2>&1"


rule review_cuts:
    input:
        lambda w: [
            f"{proposed_dir(w.speaker, w.pattern)}/{t}.cuts.proposed.tsv"
            for t in proposed_takes(w.speaker, w.pattern)
        ],
    output:
        report(
            "results/{speaker}/{pattern}/proposed/review.html",
            caption="../report/propose_review.rst",
            category="Cut proposals",
            subcategory="{speaker} {pattern}",
            labels={"take": "all proposed takes", "view": "review table"},
        ),
    log:
        "logs/{speaker}/{pattern}/review_cuts.log",
    threads: 1
    resources:
        mem_mb=300,
        runtime=5,
    params:
        title=lambda w: f"cut proposals of {w.speaker} {w.pattern}: what to look at first",
    shell:
        "corpus-tools review-cuts {input:q} --html {output:q} --title {params.title:q}"
        " > {log:q} 2>&1"
