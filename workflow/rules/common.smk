# Helpers shared by all stages: config validation, the session's takes and items,
# and the paths every stage agrees on. Only config tables are read here (parse time
# stays cheap: a cluster executor re-parses this file for every job).
#
# Every path that reaches a shell command is quoted there ({input:q}, {params.x:q});
# optional flags are built here, already quoted, by flag(). Every file a job reads is
# one of its inputs (the layout, inventory, texts, face mesh and placement too), so an
# edit to it re-runs the jobs that read it.
import shlex
import sys
from pathlib import Path

import yaml
from snakemake.utils import validate

from corpus_tools.errors import CorpusError
from corpus_tools.textio import column_of, read_tsv

validate(config, "../schemas/config.schema.yaml")


def _refuse(message):
    """Stop at parse time with one line (no traceback): bad config or table."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(1)


_SCHEMA_CHECKS = {}


def _schema_checks(schema):
    """Two validators per table schema, made once: fastjsonschema's (the schema compiled
    to Python code, the cheap check of every row at every parse) and jsonschema's (for
    a row the first refuses: the best-matching error and its column).

    snakemake.utils.validate would re-read the schema for every row.
    """
    if schema not in _SCHEMA_CHECKS:
        import fastjsonschema
        import jsonschema

        path = workflow.current_basedir.join(schema).get_path_or_uri(secret_free=True)
        with open(path) as f:
            document = yaml.safe_load(f)
        _SCHEMA_CHECKS[schema] = (
            fastjsonschema.compile(document, use_default=False),
            jsonschema.Draft202012Validator(document),
        )
    return _SCHEMA_CHECKS[schema]


def _read_rows(path, schema, required=()):
    """Rows of a TSV (corpus_tools.textio: BOM, CRLF and spaces in cells accepted),
    each validated against a JSON schema of one row; an error names file, line, column.
    """
    import fastjsonschema
    import jsonschema

    fast, full = _schema_checks(schema)
    rows = read_tsv(path, required)
    for row in rows:
        fields = {k: v for k, v in row.items() if k != "_line"}
        try:
            fast(fields)
        except fastjsonschema.JsonSchemaException as refused:
            error = jsonschema.exceptions.best_match(full.iter_errors(fields))
            where = f"line {row['_line']}"
            if error is None:  # the two disagree: refuse with the fast one's words
                raise CorpusError(refused.message, path=path, item=where) from None
            if error.path and error.path[0] in fields:
                name = error.path[0]
                where += f", column {column_of(row, name)} ({name})"
            raise CorpusError(error.message, path=path, item=where) from None
    return rows


def _load_speaker(speaker_id):
    path = Path("config/speakers") / f"{speaker_id}.yaml"
    if not path.is_file():
        raise CorpusError(
            f"speaker {speaker_id!r} is listed but {path} does not exist",
            path="config/config.yaml",
        )
    with open(path, encoding="utf-8-sig") as handle:
        spk = yaml.safe_load(handle)
    try:
        validate(spk, "../schemas/speaker.schema.yaml")
    except Exception as exc:
        raise CorpusError(" ".join(str(exc).split()), path=path) from None
    if spk["id"] != speaker_id:
        raise CorpusError(f"id {spk['id']!r} differs from the file name", path=path)
    raw = Path(spk["raw"])
    if "sample" not in spk:
        if not raw.is_dir():
            what = "is not a directory" if raw.exists() else "does not exist"
            raise CorpusError(f"raw: {spk['raw']} {what}", path=path)
        for pattern in spk["patterns"]:
            if not (raw / pattern).is_dir():
                raise CorpusError(
                    f"raw: {spk['raw']} has no {pattern}/ directory (patterns: "
                    f"{', '.join(spk['patterns'])})",
                    path=path,
                )
    return spk


def _tables_dir(spk, pattern):
    """Where takes.tsv and cuts.tsv are read at parse time.

    A captured session is read from its raw directory. A sample session that has not
    been generated yet is planned from its committed tables (config/sample/<id>/),
    which the generator reproduces exactly (tests/test_sample.py checks it).
    """
    raw = Path(spk["raw"]) / pattern
    if (raw / "takes.tsv").is_file() or "sample" not in spk:
        return raw
    return Path("config/sample") / spk["id"] / pattern


def _check_raw_files(tables, row):
    """A take's files must be there when the workflow starts: one line naming takes.tsv,
    the line and the file (a missing disk, a typo), not Snakemake's missing-input list.
    """
    for kind in ("dv", "c3d", "dat"):
        path = tables / row[kind]
        if not path.is_file():
            what = "is not a file" if path.exists() else "does not exist"
            raise CorpusError(
                f"{kind} file {row[kind]} {what} ({path})",
                path=tables / "takes.tsv",
                item=f"line {row['_line']}",
            )


REVIEWED_CUTS = "config/cuts"
"""Reviewed cut lists: config/cuts/<speaker>/<pattern>.tsv (corpus-tools review-cuts)."""


def _cut_rows(path):
    return _read_rows(path, "../schemas/cuts.schema.yaml", ("item_id",))


def _choose_cut_sources(sid, spk, pattern, tables, takes):
    """Per take, the first cut table that lists it: the reviewed list, the raw cuts.tsv,
    then the proposals of the takes script.tsv lists (corpus_tools.propose.cutsource).
    Sets each take's "source", "table", "items" and "cuts" (its rows, a param of its
    segment job: an edit re-runs the takes whose rows changed)."""
    raw = f"{spk['raw']}/{pattern}"
    candidates = [
        ("reviewed", Path(REVIEWED_CUTS) / sid / f"{pattern}.tsv", None),
        ("raw", tables / "cuts.tsv", f"{raw}/cuts.tsv"),
    ]
    found = False
    for source, path, table in candidates:
        if not path.is_file():
            continue
        found = True
        for row in _cut_rows(path):
            take = takes.get(row["take"])
            if source == "reviewed" and take is None:
                raise CorpusError(
                    f"take {row['take']!r} is not in {tables / 'takes.tsv'}",
                    path=path,
                    item=f"line {row['_line']}",
                )
            if take is None or take["source"] not in (None, source):
                continue  # a raw row naming an unknown take: refused by its plan job
            take["source"], take["table"] = source, table or str(path)
            take["items"].append(row["item_id"])
            take["cuts"].append(f"{row['item_id']} {row['tc_in']} {row['tc_out']}")
    script = tables / "script.tsv"
    if script.is_file():
        found = True
        for row in _read_rows(script, "../schemas/script.schema.yaml", ("take",)):
            take = takes.get(row["take"])
            if take is not None and take["source"] in (None, "proposed"):
                take["source"] = "proposed"
                take["table"] = (
                    f"results/{sid}/{pattern}/proposed/{row['take']}.cuts.tsv"
                )
            # a row naming an unknown take is refused, with its line, by propose-cuts
    if not found:
        raise CorpusError(
            f"no cut list for pattern {pattern}: {raw}/cuts.tsv, {raw}/script.tsv (the "
            f"cuts are then proposed) or {REVIEWED_CUTS}/{sid}/{pattern}.tsv",
            path=Path("config/speakers") / f"{sid}.yaml",
        )


def _load_session():
    """SESSION[speaker][pattern][take] = {"dv", "c3d", "dat", "items", "cuts", "source",
    "table"}."""
    session = {}
    for sid, spk in SPEAKERS.items():
        session[sid] = {}
        for pattern in spk["patterns"]:
            tables = _tables_dir(spk, pattern)
            takes = {}
            for row in _read_rows(
                tables / "takes.tsv", "../schemas/takes.schema.yaml", ("take",)
            ):
                if row["take"] in takes:
                    raise CorpusError(
                        f"take {row['take']!r} listed twice (first on line "
                        f"{takes[row['take']]['_line']})",
                        path=tables / "takes.tsv",
                        item=f"line {row['_line']}",
                    )
                takes[row["take"]] = {
                    **row,
                    "items": [],
                    "cuts": [],
                    "source": None,
                    "table": None,
                }
                if "sample" not in spk:
                    _check_raw_files(tables, row)
            _choose_cut_sources(sid, spk, pattern, tables, takes)
            session[sid][pattern] = takes
    return session


def _load_tables():
    """The layouts (validated; the jobs read them again) and the inventory rows."""
    layouts = {spk["layout"] for spk in SPEAKERS.values()}
    for layout in sorted(layouts):
        _read_rows(layout, "../schemas/layout.schema.yaml", ("name",))
    return {
        row["item_id"]: f"{row['item_id']} {row['category']} {row['subset']}"
        for row in _read_rows(
            config["inventory"], "../schemas/inventory.schema.yaml", ("item_id",)
        )
    }


try:
    SPEAKERS = {sid: _load_speaker(sid) for sid in config["speakers"]}
    SESSION = _load_session()
    INVENTORY = _load_tables()
except CorpusError as exc:
    _refuse(exc)


def flag(name, value):
    """``--name 'value'`` for an optional flag (quoted), or "" when there is no value.

    ``value`` may be an input list of at most one file (an optional input).
    """
    if isinstance(value, (list, tuple)):
        value = value[0] if len(value) else None
    if value is None or value == "":
        return ""
    return f"{name} {shlex.quote(str(value))}"


TAKES = [
    (sid, pattern, take)
    for sid, patterns in SESSION.items()
    for pattern, takes in patterns.items()
    for take in takes
]
TAKES_DIR = "results/takes"
RELEASE_NAME = f"{config['corpus']['name']}-{config['corpus']['version']}"


def raw_dir(speaker, pattern):
    return f"{SPEAKERS[speaker]['raw']}/{pattern}"


def raw_file(speaker, pattern, take, kind):
    """A raw file of a take: kind is dv, c3d or dat (paths in takes.tsv are relative)."""
    return f"{raw_dir(speaker, pattern)}/{SESSION[speaker][pattern][take][kind]}"


def take_items(speaker, pattern, take):
    return SESSION[speaker][pattern][take]["items"]


def take_inventory(speaker, pattern, take):
    """The inventory rows of the take's items as one string (a param of its segment
    job: an inventory edit re-runs the takes whose items it changes, and the plan)."""
    return ", ".join(
        INVENTORY.get(item, f"{item} -") for item in take_items(speaker, pattern, take)
    )


def take_cuts(speaker, pattern, take):
    """The take's cut rows as one string: a change to them re-runs that take alone."""
    return ", ".join(SESSION[speaker][pattern][take]["cuts"])


def cut_source(speaker, pattern, take):
    """Where a take's cuts come from: "reviewed", "raw", "proposed" or None (no cuts)."""
    return SESSION[speaker][pattern][take]["source"]


def take_cut_table(speaker, pattern, take):
    """The cut table a take's segment job reads (an ordinary input: the reviewed list,
    the raw cuts.tsv, or the take's proposed cuts written by its propose job)."""
    table = SESSION[speaker][pattern][take]["table"]
    # a take no table lists has no cuts: the pattern's merged list (none of its rows)
    return table or f"results/{speaker}/{pattern}/cuts.tsv"


def cut_takes(speaker, pattern):
    """The takes of a pattern that some cut table lists (the merged list's sources)."""
    return [t for t in takes_of(speaker, pattern) if cut_source(speaker, pattern, t)]


def proposed_takes(speaker, pattern):
    """The takes of a pattern whose cuts are proposed."""
    return [
        t
        for t in takes_of(speaker, pattern)
        if cut_source(speaker, pattern, t) == "proposed"
    ]


def propose_settings(speaker):
    """The speaker's propose: settings with the schema's defaults (pre/post roll, s)."""
    return {
        "pre_roll_s": 0.15,
        "post_roll_s": 0.2,
        **SPEAKERS[speaker].get("propose", {}),
    }


def proposed_dir(speaker, pattern):
    return f"results/{speaker}/{pattern}/proposed"


TAKE_KINDS = {
    "segment": ("mocap", "video", "audio"),
    "normalize": ("markers", "headpose"),
    "facemap": ("face",),
    "proxy": ("video_mp4",),
}
"""Product directories of a take, by the stage (take job) that writes them."""


def take_dir(speaker, pattern, take):
    """A take's own product tree: results/takes/<spk>/<pattern>/<take>/<kind>/<item>.<ext>.

    Each take job declares the kind directories it writes (directory() outputs), so the
    DAG holds a few paths per take whatever the number of utterances; the release links
    every file into data/<spk>/<pattern>/<kind>/ (payload layout unchanged).
    """
    return f"{TAKES_DIR}/{speaker}/{pattern}/{take}"


def take_kind_path(kind):
    """A kind directory of a take as a wildcard pattern (the take rules' outputs)."""
    return f"{TAKES_DIR}/{{speaker}}/{{pattern}}/{{take}}/{kind}"


def take_kind_dirs(speaker, pattern, take, stage):
    """The kind directories one stage writes for a take (the forehead pattern has no
    markers product: its four markers are the references)."""
    kinds = TAKE_KINDS[stage]
    if not has_face(pattern):
        kinds = tuple(k for k in kinds if k != "markers")
    return {k: f"{take_dir(speaker, pattern, take)}/{k}" for k in kinds}


def reuse_dir(speaker, pattern, take, stage):
    """Where a take job keeps its files by utterance fingerprint (corpus_tools.reuse): a
    cache, not an output; a re-run take job links its unchanged utterances from it."""
    return f"results/reuse/{speaker}/{pattern}/{take}/{stage}"


def take_digest_tables():
    """Every take job's digest table (corpus_tools.reuse.DIGESTS_NAME in its reuse
    store): the SHA-256 of the files it wrote, which the release need not hash again."""
    return [
        f"{reuse_dir(sid, pattern, take, stage)}/digests.tsv"
        for sid, pattern, take in TAKES
        for stage in take_stages(pattern)
    ]


def take_record(speaker, pattern, take, stage):
    """The record a take job writes last (a JSON list, one entry per utterance)."""
    return f"results/{speaker}/{pattern}/records/{take}.{stage}.json"


def take_stages(pattern):
    """The take jobs of a pattern (no face mapping for the forehead pattern; no proxies
    when config proxy.enabled is false)."""
    return [
        s
        for s in TAKE_KINDS
        if (s != "facemap" or has_face(pattern))
        and (s != "proxy" or config["proxy"]["enabled"])
    ]


def all_take_dirs():
    """Every take's product directories (what the release links into its payload)."""
    return [
        path
        for sid, pattern, take in TAKES
        for stage in take_stages(pattern)
        for path in take_kind_dirs(sid, pattern, take, stage).values()
    ]


def takes_of(speaker, pattern):
    return list(SESSION[speaker][pattern])


def tapes_of(speaker, pattern):
    """The DAT tapes (file stems) that a pattern's takes were recorded on."""
    return sorted({Path(t["dat"]).stem for t in SESSION[speaker][pattern].values()})


def tape_syncs(speaker, pattern, tape):
    """The sync results of the takes recorded on one DAT tape."""
    return [
        f"results/{speaker}/{pattern}/sync/{take}.json"
        for take, t in SESSION[speaker][pattern].items()
        if Path(t["dat"]).stem == tape
    ]


def has_face(pattern):
    """The forehead pattern measures head motion only: no face markers, no face mesh."""
    return pattern != "forehead"


PATTERNS = ("full", "half", "forehead")
"""The marker patterns (the speaker schema's patterns; the {pattern} constraint)."""
FACE_PATTERNS = "|".join(p for p in PATTERNS if has_face(p))
HEAD_PATTERNS = "|".join(p for p in PATTERNS if not has_face(p))
"""{pattern} constraints of the take rules that differ with and without a face."""


def record_files():
    """Per-take JSON records that the release merges into the utterance index (and, for
    a take cut from proposals, its cut record: cut_proposed, cut_confidence, cut_flags).
    """
    return [
        take_record(sid, pattern, take, stage)
        for sid, pattern, take in TAKES
        for stage in take_stages(pattern)
    ] + [
        take_record(sid, pattern, take, "cuts")
        for sid, pattern, take in TAKES
        if cut_source(sid, pattern, take) == "proposed"
    ]


def review_outputs():
    """The review table of every pattern with proposed takes (rule all asks for them)."""
    return [
        f"{proposed_dir(sid, pattern)}/review.html"
        for sid, patterns in SESSION.items()
        for pattern in patterns
        if proposed_takes(sid, pattern)
    ]


def describe_args():
    """Release options for the dataset card and croissant.json, shell-quoted."""
    import shlex

    corpus = config["corpus"]
    args = ["--describe"]
    for key in ("title", "description", "license", "citation", "url"):
        if corpus.get(key):
            args += [f"--{key}", str(corpus[key]).strip()]
    for creator in corpus.get("creators", []):
        args += ["--creator", creator]
    for sid, spk in SPEAKERS.items():
        args += ["--layout", f"{sid}={spk['layout']}"]
    return shlex.join(args)


def release_receipt():
    return f"results/release/{RELEASE_NAME}.json"


def sample_outputs(sid):
    spk = SPEAKERS[sid]
    files = [f"{spk['raw']}/truth/sync.tsv"]
    for pattern, takes in SESSION[sid].items():
        base = f"{spk['raw']}/{pattern}"
        files += [f"{base}/takes.tsv", f"{base}/cuts.tsv"]
        for take, row in takes.items():
            files += [f"{base}/{row['dv']}", f"{base}/{row['c3d']}"]
            files.append(f"{base}/{row['dat']}")
    return sorted(set(files))


def face_model(speaker):
    face = SPEAKERS[speaker].get("face", {})
    return {
        "mesh": face.get("mesh", "config/face/template.obj"),
        "placement": face.get("placement", "config/face/template_placement.tsv"),
    }


def report_figures():
    figures = []
    for sid, pattern, take in TAKES:
        figures.append(f"results/{sid}/{pattern}/sync/{take}.png")
    for sid, patterns in SESSION.items():
        for pattern in patterns:
            figures.append(f"results/{sid}/{pattern}/coverage.tsv")
            if has_face(pattern):
                figures.append(f"results/{sid}/{pattern}/facemap_assignment.png")
    return figures


# --- QC report (report.smk) ---

QC_FILES = (
    "coverage.html",
    "sync.html",
    "normalization.html",
    "residuals.png",
    "gaps.html",
    "gaps.png",
    "headpose.png",
    "trajectories.png",
)
"""What `corpus-tools qc` writes per speaker and pattern, in results/<spk>/<pattern>/qc/."""


def qc_take_record_files(speaker, pattern, take):
    """The records of one take's segment and normalize jobs (what its QC summary reads)."""
    return [take_record(speaker, pattern, take, s) for s in ("segment", "normalize")]


def qc_take_dirs(speaker, pattern, take):
    """The product directories a take's QC reads: mocap clips, head pose, markers."""
    dirs = take_kind_dirs(speaker, pattern, take, "normalize")
    return [take_kind_dirs(speaker, pattern, take, "segment")["mocap"], *dirs.values()]


def qc_record_files(speaker, pattern):
    """The take records one QC job reads (segment, normalize and, with a face, facemap)."""
    stages = ("segment", "normalize") + (("facemap",) if has_face(pattern) else ())
    return [
        take_record(speaker, pattern, take, stage)
        for take in takes_of(speaker, pattern)
        for stage in stages
    ]


def qc_outputs():
    """Every QC table and figure of the report (rule all asks for them)."""
    return [
        f"results/{sid}/{pattern}/qc/{name}"
        for sid, patterns in SESSION.items()
        for pattern in patterns
        for name in QC_FILES
    ]


def viewer_pages():
    """Every viewer page (rule all asks for them; none when viewer.enabled is false)."""
    if not config["viewer"]["enabled"]:
        return []
    return [
        f"results/viewer/{sid}-{pattern}.html"
        for sid, patterns in SESSION.items()
        for pattern in patterns
        if has_face(pattern)
    ]
