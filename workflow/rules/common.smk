# Helpers shared by all stages: config validation, the session's takes and items,
# and the paths every stage agrees on. Only config tables are read here (parse time
# stays cheap: a cluster executor re-parses this file for every job).
import csv
from pathlib import Path

import yaml
from snakemake.utils import validate

validate(config, "../schemas/config.schema.yaml")


def _read_rows(path, schema):
    """Rows of a TSV as dicts, each validated against a JSON schema (one row record).

    One compiled validator per table: snakemake.utils.validate re-reads the schema on
    every call (about 3 ms a row, seconds for an 875-item cut list at every parse).
    """
    import jsonschema

    with open(
        workflow.current_basedir.join(schema).get_path_or_uri(secret_free=True)
    ) as f:
        validator = jsonschema.Draft202012Validator(yaml.safe_load(f))
    with open(path, newline="", encoding="utf-8") as handle:
        rows = [
            row
            for row in csv.DictReader(handle, delimiter="\t")
            if any((v or "").strip() for v in row.values())
        ]
    for number, row in enumerate(rows, start=2):
        error = jsonschema.exceptions.best_match(validator.iter_errors(row))
        if error is not None:
            raise ValueError(f"{path}: line {number}: {error.message}")
    return rows


def _load_speaker(speaker_id):
    path = Path("config/speakers") / f"{speaker_id}.yaml"
    if not path.is_file():
        raise ValueError(
            f"config/config.yaml: speaker {speaker_id!r} is listed but {path} does not exist"
        )
    with open(path, encoding="utf-8") as handle:
        spk = yaml.safe_load(handle)
    try:
        validate(spk, "../schemas/speaker.schema.yaml")
    except Exception as exc:
        raise ValueError(f"{path}: {exc}") from None
    if spk["id"] != speaker_id:
        raise ValueError(f"{path}: id {spk['id']!r} differs from the file name")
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


SPEAKERS = {sid: _load_speaker(sid) for sid in config["speakers"]}

# SESSION[speaker][pattern][take] = {"dv", "c3d", "dat", "items": [...]}
SESSION = {}
for _sid, _spk in SPEAKERS.items():
    SESSION[_sid] = {}
    for _pat in _spk["patterns"]:
        _dir = _tables_dir(_spk, _pat)
        _takes = {
            row["take"]: {**row, "items": [], "cuts": []}
            for row in _read_rows(_dir / "takes.tsv", "../schemas/takes.schema.yaml")
        }
        for _row in _read_rows(_dir / "cuts.tsv", "../schemas/cuts.schema.yaml"):
            if _row["take"] in _takes:
                _takes[_row["take"]]["items"].append(_row["item_id"])
                _takes[_row["take"]]["cuts"].append(
                    f"{_row['item_id']} {_row['tc_in']} {_row['tc_out']}"
                )
            # a cut naming an unknown take is reported, with its line, by the plan job
        SESSION[_sid][_pat] = _takes

TAKES = [
    (sid, pattern, take)
    for sid, patterns in SESSION.items()
    for pattern, takes in patterns.items()
    for take in takes
]
DATA = "results/data"
RELEASE_NAME = f"{config['corpus']['name']}-{config['corpus']['version']}"


def raw_dir(speaker, pattern):
    return f"{SPEAKERS[speaker]['raw']}/{pattern}"


def raw_file(speaker, pattern, take, kind):
    """A raw file of a take: kind is dv, c3d or dat (paths in takes.tsv are relative)."""
    return f"{raw_dir(speaker, pattern)}/{SESSION[speaker][pattern][take][kind]}"


def take_items(speaker, pattern, take):
    return SESSION[speaker][pattern][take]["items"]


def take_cuts(speaker, pattern, take):
    """The take's cut rows as one string: a change to them re-runs that take alone."""
    return ", ".join(SESSION[speaker][pattern][take]["cuts"])


def item_files(speaker, pattern, take, kind, ext):
    """Per-utterance product files of one take: results/data/<spk>/<pattern>/<kind>/<item>.<ext>."""
    return [
        f"{DATA}/{speaker}/{pattern}/{kind}/{item}.{ext}"
        for item in take_items(speaker, pattern, take)
    ]


def takes_of(speaker, pattern):
    return list(SESSION[speaker][pattern])


def has_face(pattern):
    """The forehead pattern measures head motion only: no face markers, no face mesh."""
    return pattern != "forehead"


def record_files():
    """Per-take JSON records that the release merges into the utterance index."""
    files = []
    for sid, pattern, take in TAKES:
        base = f"results/{sid}/{pattern}/records/{take}"
        files += [f"{base}.segment.json", f"{base}.normalize.json"]
        if has_face(pattern):
            files.append(f"{base}.facemap.json")
    return files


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
    return [
        f"results/{speaker}/{pattern}/records/{take}.{stage}.json"
        for stage in ("segment", "normalize")
    ]


def qc_record_files(speaker, pattern):
    """The take records one QC job reads (segment, normalize and, with a face, facemap)."""
    stages = ("segment", "normalize") + (("facemap",) if has_face(pattern) else ())
    return [
        f"results/{speaker}/{pattern}/records/{take}.{stage}.json"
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
