# MP4 proxies (one job per take): each utterance's DV clip and synced WAV as an H.264 +
# AAC MP4 that browsers play, in results/data/<speaker>/<pattern>/video_mp4/.


for _sid, _pat, _take in TAKES:

    rule:
        name:
            f"proxy_{_sid}_{_pat}_{_take}"
        input:
            video=item_files(_sid, _pat, _take, "video", "dv"),
            audio=item_files(_sid, _pat, _take, "audio", "wav"),
            segment=f"results/{_sid}/{_pat}/records/{_take}.segment.json",
        output:
            # records first: the release asks for them (see segment.smk: producer lookup)
            records=f"results/{_sid}/{_pat}/records/{_take}.proxy.json",
            mp4=item_files(_sid, _pat, _take, "video_mp4", "mp4"),
        log:
            f"logs/{_sid}/{_pat}/proxy/{_take}.log",
        benchmark:
            f"results/benchmarks/{_sid}/{_pat}/proxy/{_take}.tsv"
        # ffmpeg runs on one thread (same bytes whatever the machine's core count)
        threads: 1
        resources:
            mem_mb=300,
            runtime=120,
        params:
            data=lambda w, input: Path(input.video[0]).parent.parent,
            preset=config["proxy"]["preset"],
            crf=config["proxy"]["crf"],
            keyint=config["proxy"]["keyint"],
            audio_kbps=config["proxy"]["audio_kbps"],
        shell:
            "corpus-tools proxy --segment-records {input.segment:q}"
            " --data-dir {params.data:q} --records {output.records:q}"
            " --preset {params.preset} --crf {params.crf} --keyint {params.keyint}"
            " --audio-kbps {params.audio_kbps} > {log:q} 2>&1"
