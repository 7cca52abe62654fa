"""The sample session: a synthetic raw session with its ground truth.

``corpus-tools sample OUT_DIR [--seed N] [--items sample|all] [--patterns ...]
[--speaker NAME]`` or :func:`corpus_tools.sample.session.generate_session` writes a raw
session in exactly the layout of DESIGN.md's raw contract, plus the truth every stage is
tested against. Same seed, same bytes.

Modules: :mod:`~corpus_tools.sample.speech` (speech and articulation drives),
:mod:`.events` (breaths, smacks, coughs, creaks, false starts; where a sound begins and
ends), :mod:`.reading` (what the speaker does with the script),
:mod:`~corpus_tools.sample.acoustics` (camera mic, drifting DAT), :mod:`.plan` (takes,
readings, noises and pauses on the timecode timeline), :mod:`.motion` (head, torso,
face, gaps), :mod:`.render` (the DV picture), :mod:`.truth` (truth tables),
:mod:`.session` (writes everything).

What is written
---------------
::

    <out>/<pattern>/dv/<take>.dv        NTSC DV 720x480, camera-mic audio on both channels
    <out>/<pattern>/mocap/<take>.c3d    <speaker>:<marker> labels, TIMECODE group, NaN gaps
    <out>/<pattern>/dat/<pattern>_tape1.wav   48 kHz 16-bit stereo (overhead, chest)
    <out>/<pattern>/takes.tsv           take, dv, c3d, dat (paths relative to the pattern)
    <out>/<pattern>/cuts.tsv            item_id, take, tc_in, tc_out (drop-frame, exclusive)
    <out>/<pattern>/script.tsv          take, item_id: the teleprompter script in order
    <out>/truth/sync.tsv                pattern, take, dat, offset_s, drift_ppm
    <out>/truth/<pattern>/readings.tsv  every reading and skipped entry (below)
    <out>/truth/<pattern>/noises.tsv    every breath, smack, cough, creak (below)
    <out>/truth/<pattern>/<take>_pose.parquet     head and torso pose per mocap frame
    <out>/truth/<pattern>/<take>_markers.parquet  noiseless markers per mocap frame
    <out>/truth/session.json            seed, speaker, takes, items, tapes, conventions

By default (``--items sample``) each pattern (``full`` 137 markers, ``half`` 78,
``forehead`` 4) has two takes of three or four script entries: six items cut (all four
categories), one item started and broken off then read fully, one read twice on request
(listed twice in the script), one skipped, breaths, smacks, a cough and a creak, about
9-13 s of DV per take; ``--items all`` reads the whole 875-item inventory per pattern in
takes of 7.5-9 minutes with the speaker's actions and noises drawn at random
(:mod:`.reading`: about 2 % false starts, 1 % repeats, 0.5 % skips, 3 % long pauses of
3-8 s, a breath in most gaps, a smack in a quarter, 2-4 coughs and 3-5 creaks per take).

Script, readings and noises
---------------------------
* ``script.tsv`` (raw, as a studio writes it): ``take``, ``item_id``; rows in reading
  order per take (the teleprompter's order); an item the speaker was asked to read again
  appears twice in a row; a skipped item is still listed.
* ``cuts.tsv`` (raw, the hand list): one row per item that was read, around its valid
  reading: ``tc_in`` is the frame holding the reading's sound start minus 0.1-0.25 s
  (floor), ``tc_out`` the frame after its end plus 0.1-0.25 s (ceil); the sound starts
  and ends with 40-80 ms of silence, so the cut opens 0.14-0.36 s before the speech
  onset and closes 0.14-0.36 s after the offset. Skipped items have no row.
* ``truth/<pattern>/readings.tsv``: one row per reading and per skipped script entry, in
  take and time order: ``take``; ``script_index`` (0-based row of the take in
  ``script.tsv``: a false start and its re-reading share one, a repeat's readings take
  the two rows); ``item_id``; ``kind`` (``full``, ``false_start`` or ``skipped``);
  ``onset_s``, ``offset_s`` (true speech onset and offset in s since the take's first DV
  frame, video clock; empty when skipped); ``valid`` (1 for the last complete reading of
  the item in the take, the one ``cuts.tsv`` cuts; else 0).
* ``truth/<pattern>/noises.tsv``: ``take``, ``kind`` (``breath``, ``smack``, ``cough``,
  ``creak``), ``onset_s``, ``offset_s`` (same clock).
* Onset and offset, readings and noises alike, are measured on the clean source sound
  before any microphone: the first and last sample whose 5 ms RMS envelope is within
  30 dB of the sound's loudest 5 ms (:func:`.events.sound_span`). The source is on the
  video clock and both recorders hear it (the DAT close, the camera through the room),
  so the same instants hold in the DV audio and, through the sync, in the DAT.
* The mouth follows the sounds: closed before and after each reading, open in a false
  start; a smack parts the lips briefly, a cough opens the mouth wide, half the breaths
  open it slightly, a creak does not move it.

Time
----
* Each pattern is one drop-frame timecode timeline: frame ``n`` at ``n * 1001/30000`` s.
  Take start timecodes differ per take (full in hour 01, half 02, forehead 03); a few
  seconds of silence separate takes (the DAT runs on, DV and Vicon stop).
* The C3D trial of a take starts ``pre_frames`` (2-11) video frames before the DV and
  ends ``post_frames`` after it; its TIMECODE is its first video frame, 4 subframes per
  frame: mocap frame ``i`` lies at ``c3d_start_frame * 1001/30000 + i * 1001/120000`` s
  (119.88 Hz; the header says 120).
* DV audio sample ``i`` of a take lies at ``dv_start_frame * 1001/30000 + i / 48000`` s.
* DAT sample ``j`` lies at ``start_s + j / (48000 * (1 + drift_ppm * 1e-6))`` s (tape
  starts 3-8 s before the first take, ends 2-5 s after the last; drift 10-60 ppm, sign
  alternating between patterns). Truth ``offset_s`` is the DAT time of a take's first DV
  frame: ``(dv_start_frame * 1001/30000 - start_s) * (1 + drift_ppm * 1e-6)``; a video
  time ``t`` of the take is at DAT time ``offset_s + t * (1 + drift_ppm * 1e-6)``. No
  acoustic delay between the microphones.

Space (mm)
----------
* **Head frame** = the layout's template frame: origin at the temple midpoint, +x to the
  speaker's left, +y up, +z forward. A marker at rest sits at its layout ``x_mm, y_mm,
  z_mm``; head references (forehead, temples, nose bridge) are rigid in it.
* **Neck frame**: the torso's frame, equal to the template frame at rest; neck references
  are rigid in it, the other neck markers stretch a little with head pitch.
* **Lab frame** (C3D points): +X speaker's left, +Y away from the camera (the speaker
  faces -Y), +Z up; the head origin rests at (0, 0, 1600).
* **Pose**: ``lab = R(q) @ p + t`` with ``q = (qw, qx, qy, qz)``, ``qw >= 0``; head pose
  for head and face markers, torso pose (``nqw .. ntz``) for neck markers.
* C3D points are the true lab positions plus 0.2 mm (std per coordinate) of noise; gaps
  (NaN, residual -1) are short (2-10 frames) or long (0.2-1 s) on face markers and short
  on one temple or forehead marker at a time, none in the first 10 frames of a pattern's
  first take.
"""
