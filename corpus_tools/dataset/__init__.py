"""Load a released corpus into numpy arrays: the user's entry point.

Read :func:`open_release` first: it opens a release directory (a BagIt bag written by
``corpus-tools release``), optionally re-hashing every payload file against the
manifest, and returns a :class:`Release` whose :meth:`Release.utterances` lists and
filters utterances. An :class:`Utterance` reads its audio, video frames, markers, head
pose and face motion, each with its own times (seconds from the clip start, the one time
base of the data card ``docs/DATA.md``).

No Snakemake, no torch, and nothing heavier than pyarrow and soundfile is imported until
an array is asked for; video decoding runs the ffmpeg binary shipped by imageio-ffmpeg.
"""

from corpus_tools.dataset.arrays import Audio, FaceMotion, HeadPose, Markers, Video
from corpus_tools.dataset.release import Release, open_release
from corpus_tools.dataset.utterance import Utterance

__all__ = [
    "Audio",
    "FaceMotion",
    "HeadPose",
    "Markers",
    "Release",
    "Utterance",
    "Video",
    "open_release",
]
