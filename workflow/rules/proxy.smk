# MP4 proxies (one job per take): each utterance's DV clip and synced WAV as an H.264 +
# AAC MP4 that browsers play, in results/takes/<speaker>/<pattern>/<take>/video_mp4/.


for _sid, _pat, _take in TAKES:

    rule:
        name:
            f"proxy_{_sid}_{_pat}_{_take}"
        input:
            # the segment record lists the take's items, in its video and audio dirs
            segment=take_record(_sid, _pat, _take, "segment"),
            video=take_kind_dirs(_sid, _pat, _take, "segment")["video"],
            audio=take_kind_dirs(_sid, _pat, _take, "segment")["audio"],
        output:
            records=take_record(_sid, _pat, _take, "proxy"),
            mp4=directory(take_kind_dirs(_sid, _pat, _take, "proxy")["video_mp4"]),
        log:
            f"logs/{_sid}/{_pat}/proxy/{_take}.log",
        benchmark:
            f"results/benchmarks/{_sid}/{_pat}/proxy/{_take}.tsv"
        # ffmpeg runs on one thread (same bytes whatever the machine's core count)
        threads: 1
        resources:
            mem_mb=1000,
            runtime=120,
        params:
            # unchanged utterances are linked from here (a cache, not an output)
            reuse=reuse_dir(_sid, _pat, _take, "proxy"),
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
