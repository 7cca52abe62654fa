# MP4 proxies (one job per take): each utterance's DV clip and synced WAV as an H.264 +
# AAC MP4 that browsers play, in results/takes/<speaker>/<pattern>/<take>/video_mp4/.


rule proxy:
    input:
        # the segment record lists the take's items, in its video and audio dirs
        segment=take_record("{speaker}", "{pattern}", "{take}", "segment"),
        video=take_kind_path("video"),
        audio=take_kind_path("audio"),
    output:
        records=take_record("{speaker}", "{pattern}", "{take}", "proxy"),
        mp4=directory(take_kind_path("video_mp4")),
    log:
        "logs/{speaker}/{pattern}/proxy/{take}.log",
    benchmark:
        "results/benchmarks/{speaker}/{pattern}/proxy/{take}.tsv"
    # ffmpeg runs on one thread (same bytes whatever the machine's core count)
    threads: 1
    resources:
        mem_mb=1000,
        runtime=120,
    params:
        # unchanged utterances are linked from here (a cache, not an output)
        reuse=reuse_dir("{speaker}", "{pattern}", "{take}", "proxy"),
        data=lambda w, input: Path(input.video).parent,
        preset=config["proxy"]["preset"],
        crf=config["proxy"]["crf"],
        keyint=config["proxy"]["keyint"],
        audio_kbps=config["proxy"]["audio_kbps"],
    shell:
        "corpus-tools proxy --segment-records {input.segment:q}"
        " --data-dir {params.data:q} --records {output.records:q}"
        " --preset {params.preset} --crf {params.crf} --keyint {params.keyint}"
        " --audio-kbps {params.audio_kbps} --reuse-dir {params.reuse:q} > {log:q} 2>&1"
