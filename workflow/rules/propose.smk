# Cut proposals: one job per take whose cuts no reviewed list and no raw cuts.tsv gives
# (common.smk chooses the source at parse time), after its sync; the take's segment job
# reads the proposed cuts.tsv. Per pattern: the merged cut list (what plan and coverage
# read) and, with proposals, the review table of the report.


rule propose:
    input:
        probe="results/{speaker}/{pattern}/probe/{take}.json",
        sync="results/{speaker}/{pattern}/sync/{take}.json",
        takes=lambda w: f"{raw_dir(w.speaker, w.pattern)}/takes.tsv",
        script=lambda w: f"{raw_dir(w.speaker, w.pattern)}/script.tsv",
        inventory=config["inventory"],
        layout=lambda w: SPEAKERS[w.speaker]["layout"],
        dat=lambda w: raw_file(w.speaker, w.pattern, w.take, "dat"),
        c3d=lambda w: raw_file(w.speaker, w.pattern, w.take, "c3d"),
        texts=[config["texts"]] if config.get("texts") else [],
    output:
        # the plain cut table first: what the segment job asks for
        cuts="results/{speaker}/{pattern}/proposed/{take}.cuts.tsv",
        proposed="results/{speaker}/{pattern}/proposed/{take}.cuts.proposed.tsv",
        record=take_record("{speaker}", "{pattern}", "{take}", "cuts"),
        figure=report(
            "results/{speaker}/{pattern}/proposed/{take}.png",
            caption="../report/propose.rst",
            category="Cut proposals",
            subcategory="{speaker} {pattern}",
            labels={"take": "{take}", "view": "review figure"},
        ),
    log:
        "logs/{speaker}/{pattern}/propose/{take}.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/propose/{take}.tsv"
    threads: 1
    resources:
        mem_mb=800,
        runtime=30,
    params:
        take="{take}",
        speaker="{speaker}",
        pattern="{pattern}",
        raw=lambda w: raw_dir(w.speaker, w.pattern),
        pre=lambda w: propose_settings(w.speaker)["pre_roll_s"],
        post=lambda w: propose_settings(w.speaker)["post_roll_s"],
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
