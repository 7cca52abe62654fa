"""MP4 proxies: each utterance's DV clip and synced WAV as a browser-playable H.264/AAC MP4.

The release keeps the DV frames byte for byte (the source of truth); the proxy is what a
user plays, decodes with any library, or shows in a browser. Read first:
:func:`.encode.encode_proxy` (the ffmpeg arguments and why each is there), then
:func:`.mp4.read_tracks` (the checks made on every file written: frame count, constant
frame duration, the audio's edit list that skips AAC's encoder delay).
"""
