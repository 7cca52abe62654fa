"""Assemble a corpus release: a versioned, checksummed BagIt bag and its version record.

Inputs are a *staging tree* laid out exactly as the payload (``<speaker>/<pattern>/{video,
audio,mocap,markers,headpose,face}/<item>.<ext>``, written by the other stages) and the
per-utterance records that become ``data/utterances.parquet``. Outputs:

``<corpus_root>/<name>-<version>/``
    The release, a BagIt bag (:mod:`corpus_tools.release.bag`). It is assembled in a hidden
    temporary directory beside the target (``.<name>-<version>.<random>.part``) and renamed
    into place only when complete, so a failed build leaves no partial release. Payload
    files are **hard-linked** from staging when the file system allows (no copy of a
    multi-gigabyte corpus), copied otherwise. Hard links are safe because every stage writes
    through :func:`corpus_tools.atomic.atomic_path` (temp name + rename): rebuilding a
    staging file gives it a new inode and leaves the released one untouched. A tool that
    edited a staging file *in place* would change the release too; ``corpus-tools verify``
    detects that. Payload files are made readable by all (as the umask allows): the
    stages' ``mkstemp`` files are 0600. A build killed by a signal can leave its
    ``.part`` directory behind; it is never mistaken for a release, and the next release
    of the same name deletes it. Temporary files of killed stage jobs in staging
    (:func:`corpus_tools.atomic.is_temp_name`) are left out of the payload and deleted;
    any other hidden file in staging is refused.
``manifests/<name>-<version>/``
    The version record, committed to git: ``manifest-sha256.txt`` (byte-identical to the
    release's) and ``version.json`` (counts and hashes per subtree, the root hash, tool
    versions; no timestamps unless a date is given).

The corpus version is the semantic version from config plus the root hash of the payload
manifest (defined in :mod:`corpus_tools.release.manifest`). Safety rules:

* If a record for the version exists and this build's manifest differs from it, the build
  is refused with a per-subtree summary of what changed: bump the version.
* If the release directory exists with identical content, nothing is done. If it exists
  with different content (payload or tag files), the build is refused: a release is never
  overwritten.

The payload manifest and root hash do not depend on the environment, but ``bag-info.txt``
lists tool versions (and ``version.json`` too), so the bag as a whole is byte-identical
only under the same pinned dependencies. The Parquet index is written by pyarrow, so a
pyarrow upgrade may change its bytes and with them the root hash.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import re
import secrets
import shutil
import subprocess
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

import pyarrow as pa

from corpus_tools import __version__
from corpus_tools.atomic import remove_stale_temps, write_text_atomic
from corpus_tools.checks import check_option
from corpus_tools.errors import CorpusError
from corpus_tools.release.bag import (
    BAG_INFO_NAME,
    ROOT_LABEL,
    payload_oxum,
    tag_file_texts,
    verify_release,
    write_tag_files,
)
from corpus_tools.release.card import CARD_NAME, dataset_card
from corpus_tools.release.croissant import (
    CROISSANT_NAME,
    About,
    croissant_bytes,
    croissant_document,
)
from corpus_tools.release.digest_cache import DigestCache
from corpus_tools.release.index import (
    INDEX_NAME,
    PATH_COLUMNS,
    build_utterance_index,
    write_index_parquet,
)
from corpus_tools.release.manifest import (
    MANIFEST_NAME,
    FileDigest,
    ManifestDiff,
    diff_entries,
    format_manifest,
    hash_files,
    parse_manifest,
    read_manifest,
    root_hash,
    subtree_hashes,
    subtree_of,
)
from corpus_tools.release.staging import Staging

VERSION_RECORD_NAME = "version.json"
"""File name of the version record beside the committed manifest."""

ROOT_HASH_DEFINITION = (
    "sha256 over the lines '<subtree>\\t<subtree sha256>\\n' sorted by subtree; a subtree "
    "(first two directory levels under data/, '.' for files directly in data/) hashes its "
    "manifest-sha256.txt lines '<sha256>  <path>\\n' in manifest order"
)

Mode = Literal["release", "record", "check"]
MODES: tuple[Mode, ...] = get_args(Mode)

_SEMVER = re.compile(
    r"^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)"
    r"(?:-[0-9A-Za-z-]+(?:\.[0-9A-Za-z-]+)*)?(?:\+[0-9A-Za-z-]+(?:\.[0-9A-Za-z-]+)*)?$"
)
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")
_RESERVED_LABELS = (
    "Bag-Software-Agent",
    "Bagging-Date",
    "External-Identifier",
    "Corpus-Name",
    "Corpus-Version",
    ROOT_LABEL,
    "Payload-Oxum",
    "Tool-Version",
)
_TOOL_DISTRIBUTIONS = ("numpy", "pyarrow", "ezc3d", "soxr", "soundfile")


@dataclass(frozen=True)
class SubtreeSummary:
    """Counts and hash of one subtree (one speaker and pattern, or ``.``).

    Attributes
    ----------
    files
        Payload files in the subtree.
    size_bytes
        Their total size in bytes.
    sha256
        Subtree hash (see :mod:`corpus_tools.release.manifest`).
    """

    files: int
    size_bytes: int
    sha256: str


@dataclass(frozen=True)
class ReleaseResult:
    """What :func:`assemble_release` did.

    Attributes
    ----------
    name, version
        Corpus name and semantic version.
    root_sha256
        Root hash of this build's payload manifest.
    status
        ``created`` (release renamed into place), ``unchanged`` (identical release already
        there), ``recorded`` (record-only mode), ``matches`` / ``differs`` (check mode).
    release_dir
        The release directory (None in record and check modes).
    record_dir
        ``manifests/<name>-<version>``.
    n_files, total_bytes
        Payload files (including the index) and their total size in bytes.
    n_utterances
        Rows of the index.
    subtrees
        Subtree name -> counts and hash, sorted by name.
    transfer
        How payload files got into a created release: ``hardlink``, ``copy``, ``mixed``
        (links failed part-way, e.g. on a cross-device file); None otherwise.
    record_diff
        Check mode: the difference from the committed record (None when it matches).
    stale_temps
        Staging paths of temporary files left by killed writers
        (:func:`corpus_tools.atomic.is_temp_name`): removed (release and record modes) or
        ignored (check mode); never part of the payload.
    digests_reused, digests_hashed
        Payload files whose digest came from the cache or the take jobs' tables, and
        files read and hashed by the release itself.
    """

    name: str
    version: str
    root_sha256: str
    status: str
    release_dir: Path | None
    record_dir: Path
    n_files: int
    total_bytes: int
    n_utterances: int
    subtrees: Mapping[str, SubtreeSummary] = field(default_factory=dict)
    transfer: str | None = None
    record_diff: ManifestDiff | None = None
    stale_temps: tuple[str, ...] = ()
    digests_reused: int = 0
    digests_hashed: int = 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (a receipt for a workflow rule); paths as strings."""
        return {
            "name": self.name,
            "version": self.version,
            "root_sha256": self.root_sha256,
            "status": self.status,
            "release_dir": None if self.release_dir is None else str(self.release_dir),
            "record_dir": str(self.record_dir),
            "files": self.n_files,
            "bytes": self.total_bytes,
            "utterances": self.n_utterances,
            "subtrees": {s: v.sha256 for s, v in self.subtrees.items()},
            "differs_from_record": None
            if self.record_diff is None
            else self.record_diff.subtrees(),
        }

    def summary(self) -> str:
        """One paragraph for the command line."""
        where = self.release_dir if self.release_dir is not None else self.record_dir
        how = f" ({self.transfer})" if self.transfer else ""
        lines = [
            f"{self.status} {where}{how}: {self.name} {self.version}, "
            f"{self.n_files} files, {self.total_bytes} bytes, "
            f"{self.n_utterances} utterances, {len(self.subtrees)} subtrees",
            f"root sha256 {self.root_sha256}",
        ]
        if self.stale_temps:
            lines.append(
                f"{len(self.stale_temps)} temporary file(s) of killed jobs left out of "
                f"staging, e.g. {self.stale_temps[0]}"
            )
        if self.record_diff is not None:
            lines.append(self.record_diff.summary())
        return "\n".join(lines)


@dataclass(frozen=True)
class _Content:
    entries: dict[str, str]
    subtrees: dict[str, SubtreeSummary]
    root: str
    total_bytes: int
    tag_files: dict[str, bytes]
    version_json: str


def tool_versions() -> dict[str, str]:
    """Versions of the tools whose output is in the corpus, name -> version string.

    ``corpus_tools``, the Python distributions in :data:`_TOOL_DISTRIBUTIONS` and the
    ffmpeg binary of imageio-ffmpeg (``unavailable`` if it cannot be run).
    """
    versions = {"corpus_tools": __version__}
    for dist in _TOOL_DISTRIBUTIONS:
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = "not installed"
    try:
        import imageio_ffmpeg

        versions["ffmpeg"] = imageio_ffmpeg.get_ffmpeg_version()
    except (ImportError, OSError, RuntimeError, subprocess.CalledProcessError):
        versions["ffmpeg"] = "unavailable"
    return dict(sorted(versions.items()))


def check_name_version(name: str, version: str) -> None:
    """Refuse a corpus name that is not a plain word, or a version that is not semver."""
    if not _NAME.match(name):
        raise CorpusError(f"corpus name {name!r} must match [A-Za-z0-9][A-Za-z0-9_-]*")
    if not _SEMVER.match(version):
        raise CorpusError(f"corpus version {version!r} is not a semantic version (1.2.3)")


def _check_date(date: str | None) -> None:
    if date is None:
        return
    try:
        ok = datetime.date.fromisoformat(date).isoformat() == date
    except ValueError:
        ok = False
    if not ok:
        raise CorpusError(f"date {date!r} must be YYYY-MM-DD")


def _bag_info(
    name: str,
    version: str,
    root: str,
    oxum: str,
    tools: Mapping[str, str],
    date: str | None,
    extra: Mapping[str, str | Sequence[str]] | None,
) -> list[tuple[str, str]]:
    """bag-info pairs: ours in a fixed order, then the caller's sorted by label."""
    items = [("Bag-Software-Agent", f"corpus_tools {__version__}")]
    if date is not None:
        items.append(("Bagging-Date", date))
    items += [
        ("External-Identifier", f"{name}-{version}"),
        ("Corpus-Name", name),
        ("Corpus-Version", version),
        (ROOT_LABEL, root),
        ("Payload-Oxum", oxum),
    ]
    items += [("Tool-Version", f"{tool} {tools[tool]}") for tool in sorted(tools)]
    reserved = {label.lower() for label in _RESERVED_LABELS}
    for label in sorted(extra or {}):
        if label.lower() in reserved:
            raise CorpusError(f"bag-info label {label!r} is set by the release itself")
        values = (extra or {})[label]
        for value in [values] if isinstance(values, str) else values:
            items.append((label, value))
    return items


def _content(
    digests: Mapping[str, FileDigest],
    *,
    name: str,
    version: str,
    table: pa.Table,
    tools: Mapping[str, str],
    date: str | None,
    bag_info_extra: Mapping[str, str | Sequence[str]] | None,
    about: About | None = None,
    layouts: Mapping[str, Sequence[Mapping[str, str]]] | None = None,
) -> _Content:
    """Manifest, subtree hashes, root, tag files and version record of one build."""
    entries = {p: d.sha256 for p, d in sorted(digests.items())}
    hashes = subtree_hashes(entries)
    files: dict[str, int] = {}
    sizes: dict[str, int] = {}
    for path, digest in digests.items():
        sub = subtree_of(path)
        files[sub] = files.get(sub, 0) + 1
        sizes[sub] = sizes.get(sub, 0) + digest.size_bytes
    subtrees = {s: SubtreeSummary(files[s], sizes[s], hashes[s]) for s in sorted(hashes)}
    root = root_hash(hashes)
    total = sum(d.size_bytes for d in digests.values())
    oxum = payload_oxum(total, len(digests))
    info = _bag_info(name, version, root, oxum, tools, date, bag_info_extra)
    per_subtree: dict[str, int] = {}
    for speaker, pattern in zip(
        table.column("speaker").to_pylist(),
        table.column("pattern").to_pylist(),
        strict=True,
    ):
        key = f"{speaker}/{pattern}"
        per_subtree[key] = per_subtree.get(key, 0) + 1
    record: dict[str, Any] = {
        "name": name,
        "version": version,
        "release": f"{name}-{version}",
        "root_sha256": root,
        "root_hash_definition": ROOT_HASH_DEFINITION,
        "files": len(digests),
        "bytes": total,
        "payload_oxum": oxum,
        "subtrees": {
            s: {"files": v.files, "bytes": v.size_bytes, "sha256": v.sha256}
            for s, v in subtrees.items()
        },
        "utterances": {
            "total": table.num_rows,
            "per_subtree": dict(sorted(per_subtree.items())),
        },
        "tool_versions": dict(sorted(tools.items())),
    }
    if date is not None:
        record["date"] = date
    return _Content(
        entries=entries,
        subtrees=subtrees,
        root=root,
        total_bytes=total,
        tag_files=tag_file_texts(
            entries,
            info,
            _description_files(digests, name, version, root, table, tools, about, layouts),
        ),
        version_json=json.dumps(record, indent=2, sort_keys=True) + "\n",
    )


def _description_files(
    digests: Mapping[str, FileDigest],
    name: str,
    version: str,
    root: str,
    table: pa.Table,
    tools: Mapping[str, str],
    about: About | None,
    layouts: Mapping[str, Sequence[Mapping[str, str]]] | None,
) -> dict[str, bytes]:
    """``croissant.json`` and the card ``README.md`` (none when ``about`` is None)."""
    if about is None:
        return {}
    doc = croissant_document(
        name=name, version=version, root_sha256=root, digests=digests,
        index_schema=table.schema, about=about,
    )  # fmt: skip
    card = dataset_card(
        name=name, version=version, root_sha256=root, digests=digests, index=table,
        about=about, layouts=layouts, tools=tools,
    )  # fmt: skip
    return {CROISSANT_NAME: croissant_bytes(doc), CARD_NAME: card.encode("utf-8")}


_CORE_PATHS = ("video_path", "audio_path", "mocap_path")
"""Path columns every utterance must have (its clips); the others must be there for all
utterances of a speaker and pattern or for none (the forehead pattern has no face)."""


def _check_payload_complete(table: Any, staging: Staging) -> None:
    """Refuse a release with an utterance missing a file its pattern has.

    A per-utterance file deleted from staging after its take job ran is not rebuilt by
    Snakemake while the job's records are up to date, and the index would silently get a
    null path: better to stop and say which file, and how to get it back.
    """
    rows = table.select(
        [
            "utterance_id",
            "speaker",
            "pattern",
            "take",
            "item_id",
            *(c for c, _, _ in PATH_COLUMNS),
        ]
    ).to_pylist()
    present: dict[tuple[str, str], set[str]] = {}
    for row in rows:
        have = {c for c, _, _ in PATH_COLUMNS if row[c] is not None}
        present.setdefault((row["speaker"], row["pattern"]), set()).update(have)
    for row in rows:
        expected = set(_CORE_PATHS) | present[(row["speaker"], row["pattern"])]
        lost = [(sub, ext) for c, sub, ext in PATH_COLUMNS if c in expected and not row[c]]
        if lost:
            sub, ext = lost[0]
            rel = f"{row['speaker']}/{row['pattern']}/{sub}/{row['item_id']}.{ext}"
            raise CorpusError(
                f"{row['utterance_id']} has no {sub} .{ext} file in staging (deleted after "
                f"its take {row['take']} was built?); rebuild that take (in the "
                "workflow: `snakemake -c2 --forcerun <stage>_<speaker>_<pattern>_<take>`"
                " for the stage that writes it)",
                path=staging.source_of(rel, row["take"]),
            )


def _remove_stale_temp_dirs(root_dir: Path, release_name: str) -> None:
    """Delete ``.<release>.<12 hex>.part`` directories left by a killed release.

    Only this release's own pattern: one release job runs at a time (the workflow's lock),
    so such a directory belongs to a dead process.
    """
    pattern = re.compile(rf"^\.{re.escape(release_name)}\.[0-9a-f]{{12}}\.part$")
    for entry in root_dir.iterdir():
        if pattern.match(entry.name) and entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)


def _make_temp_dir(root_dir: Path, release_name: str) -> Path:
    """Create ``.<release>.<random>.part`` in ``root_dir`` (mode from the umask).

    Not :func:`tempfile.mkdtemp`: its mode 0700 would carry over to the release.
    """
    for _ in range(100):
        tmp = root_dir / f".{release_name}.{secrets.token_hex(6)}.part"
        try:
            tmp.mkdir()
        except FileExistsError:
            continue
        return tmp
    raise CorpusError("cannot create a temporary release directory", path=root_dir)


def _make_readable(data_dir: Path, payload: Sequence[str]) -> None:
    """Add read permission (as far as the umask allows) to every payload file.

    Files written through :func:`corpus_tools.atomic.atomic_path` are created by
    ``mkstemp`` with mode 0600; a corpus is meant to be read by others. With hard links
    this also changes the staging file's mode (never its content).
    """
    umask = os.umask(0)
    os.umask(umask)
    wanted = 0o444 & ~umask
    for rel in payload:
        path = data_dir.parent / rel
        mode = path.stat().st_mode & 0o7777
        if mode & wanted != wanted:
            path.chmod(mode | wanted)


def _populate(staging: Staging, data_dir: Path) -> str:
    """Hard-link (or copy) the staging files into ``data_dir``; return how."""
    linked = copied = 0
    use_links = True
    for rel, src in staging.files.items():
        dst = data_dir / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if use_links:
            try:
                os.link(src, dst)
                linked += 1
                continue
            except OSError:
                use_links = False  # other file system, or links not allowed: copy the rest
        shutil.copyfile(src, dst)
        copied += 1
    return "hardlink" if not copied else "copy" if not linked else "mixed"


def _record_diff(record_dir: Path, entries: Mapping[str, str]) -> ManifestDiff | None:
    """This build against the committed record's manifest (None: no record yet)."""
    mpath = record_dir / MANIFEST_NAME
    if not mpath.exists():
        return None
    return diff_entries(
        read_manifest(mpath), entries, a_label=str(mpath), b_label="this build"
    )


def _refuse_changed_version(version: str, record_dir: Path, diff: ManifestDiff) -> None:
    raise CorpusError(
        f"version {version} is already released with different content:\n"
        f"{diff.summary()}\n"
        "A released version's manifest never changes: bump the version in config "
        "(config/config.yaml) to release this content.",
        path=record_dir,
    )


def _check_existing(target: Path, content: _Content) -> None:
    """Return if ``target`` holds exactly this build; refuse otherwise (never overwrite)."""
    problems: list[str] = []
    expected = sorted([*content.tag_files, "data"])
    present = sorted(os.listdir(target))
    if present != expected:
        problems.append(f"top-level entries {present} are not {expected}")
    for tag in sorted(content.tag_files):
        path = target / tag
        if not path.is_file() or path.read_bytes() != content.tag_files[tag]:
            problems.append(f"{tag} differs")
    mpath = target / MANIFEST_NAME
    if mpath.is_file() and f"{MANIFEST_NAME} differs" in problems:
        old = parse_manifest(mpath.read_text("utf-8"), source=mpath)
        problems.append(
            diff_entries(
                old, content.entries, a_label=str(mpath), b_label="this build"
            ).summary()
        )
    info = target / BAG_INFO_NAME
    if info.is_file() and f"{BAG_INFO_NAME} differs" in problems:
        old_lines = set(info.read_text("utf-8").splitlines())
        new_lines = content.tag_files[BAG_INFO_NAME].decode("utf-8").splitlines()
        problems += [
            f"  {BAG_INFO_NAME} now: {line}" for line in new_lines if line not in old_lines
        ]
    if problems:
        raise CorpusError(
            "release directory exists with different content and is never overwritten:\n"
            + "\n".join(problems)
            + "\nBump the version in config, or move the old release away yourself.",
            path=target,
        )
    report = verify_release(target)
    if not report.ok:
        raise CorpusError(
            "release directory exists but no longer matches its own manifest (damaged or "
            "edited?); it is left untouched:\n" + report.summary(),
            path=target,
        )


def _write_record(record_dir: Path, content: _Content) -> None:
    """Write or refresh the record's manifest and ``version.json`` (only if they differ)."""
    texts = {
        MANIFEST_NAME: format_manifest(content.entries),
        VERSION_RECORD_NAME: content.version_json,
    }
    if record_dir.is_dir():
        remove_stale_temps(record_dir)  # of a release killed while writing the record
    for fname, text in texts.items():
        path = record_dir / fname
        if not path.is_file() or path.read_text("utf-8") != text:
            write_text_atomic(path, text)


def assemble_release(
    staging_dir: str | os.PathLike[str] | None,
    records: Iterable[Mapping[str, Any]],
    *,
    take_dirs: Sequence[str | os.PathLike[str]] = (),
    corpus_root: str | os.PathLike[str] | None,
    name: str,
    version: str,
    manifests_dir: str | os.PathLike[str],
    texts: Mapping[str, str] | None = None,
    bag_info_extra: Mapping[str, str | Sequence[str]] | None = None,
    date: str | None = None,
    mode: Mode = "release",
    tools: Mapping[str, str] | None = None,
    digest_cache: str | os.PathLike[str] | None = None,
    digest_seeds: Sequence[str | os.PathLike[str]] = (),
    about: About | None = None,
    layouts: Mapping[str, Sequence[Mapping[str, str]]] | None = None,
) -> ReleaseResult:
    """Build ``<corpus_root>/<name>-<version>/`` and its record in ``manifests_dir``.

    Parameters
    ----------
    staging_dir
        Tree laid out as the payload (``<speaker>/<pattern>/<kind>/<item>.<ext>``), or
        None with ``take_dirs``.
    records
        Per-utterance partial records (:func:`corpus_tools.release.index.load_records`).
    take_dirs
        Instead of a staging tree: the take directories
        ``<speaker>/<pattern>/<take>/<kind>/`` whose files make the payload
        (:meth:`corpus_tools.release.staging.Staging.from_take_dirs`).
    corpus_root
        Where release directories live (required in ``release`` mode).
    name, version
        Corpus name and semantic version (from config).
    manifests_dir
        The committed ``manifests/`` directory.
    texts
        item_id -> prompt text for the index (optional, licensed separately).
    bag_info_extra
        More bag-info labels (``Source-Organization``…); values are strings or lists.
    date
        ``YYYY-MM-DD`` written as ``Bagging-Date`` and into the record; None writes no
        date, which keeps the bag byte-identical across rebuilds.
    mode
        ``release``: build the bag and write the record. ``record``: write the record only
        (no release dir). ``check``: compare with the committed record, write nothing.
    tools
        Tool versions for bag-info and the record; default :func:`tool_versions`.
    digest_cache
        A :class:`~corpus_tools.release.digest_cache.DigestCache` file: files whose inode,
        size and modification time are unchanged since the last release are not hashed again
        (an incremental rebuild re-hashes only what its jobs rewrote). None hashes all.
    digest_seeds
        More digest tables, only read: the take jobs' (a
        :class:`corpus_tools.reuse.ReuseStore` hashes each file it keeps right after the
        job wrote it), so the release takes their digests instead of reading the files
        again. Trusted only for a file with
        the same inode, size and modification time (:mod:`corpus_tools.digests`).
    about
        Description, licence, citation… (config ``corpus:``): with it the bag also gets
        ``croissant.json`` (:mod:`corpus_tools.release.croissant`) and the dataset card
        ``README.md`` (:mod:`corpus_tools.release.card`) as tag files; None writes
        neither.
    layouts
        Speaker id -> marker layout rows, for the card's marker map.

    Returns
    -------
    ReleaseResult

    Raises
    ------
    CorpusError
        Bad input; a build whose manifest differs from the committed record (release and
        record modes); an existing release dir with different content; check mode
        without a record.
    """
    check_name_version(name, version)
    _check_date(date)
    check_option("release mode", mode, MODES)
    if (staging_dir is None) == (not take_dirs):
        raise CorpusError("give a staging directory or take directories (one of them)")
    staging = (
        Staging.from_take_dirs(take_dirs, remove_temps=mode != "check")
        if staging_dir is None
        else Staging.from_tree(staging_dir, remove_temps=mode != "check")
    )
    rels, stale = list(staging.files), list(staging.stale)
    records = list(records)
    if not records:
        raise CorpusError("no utterance records given: the index would be empty")
    table = build_utterance_index(records, files=staging.files, texts=texts)
    _check_payload_complete(table, staging)
    release_name = f"{name}-{version}"
    record_dir = Path(manifests_dir) / release_name
    tools = tool_versions() if tools is None else dict(tools)
    common = dict(
        name=name, version=version, table=table, tools=tools, date=date,
        bag_info_extra=bag_info_extra, about=about, layouts=layouts,
    )  # fmt: skip
    payload = [f"data/{rel}" for rel in rels] + [f"data/{INDEX_NAME}"]
    cache = DigestCache(digest_cache, digest_seeds)

    if mode != "release":
        with tempfile.TemporaryDirectory(prefix="corpus-index-") as td:
            write_index_parquet(table, Path(td) / INDEX_NAME)
            digests = {f"data/{k}": cache.digest(v) for k, v in staging.files.items()}
            digests[f"data/{INDEX_NAME}"] = hash_files(td, [INDEX_NAME])[INDEX_NAME]
        content = _content(dict(sorted(digests.items())), **common)
        diff = _record_diff(record_dir, content.entries)
        if mode == "check":
            if diff is None:
                raise CorpusError(
                    "no version record to check against: build the release first",
                    path=record_dir,
                )
            status = "matches" if diff.identical else "differs"
        else:
            if diff is not None and not diff.identical:
                _refuse_changed_version(version, record_dir, diff)
            _write_record(record_dir, content)
            status = "recorded"
        cache.save()
        return _result(name, version, status, None, record_dir, content, table, None,
                       None if diff is None or diff.identical else diff,
                       stale, cache)  # fmt: skip

    if corpus_root is None:
        raise CorpusError("release mode needs a corpus root directory")
    root_dir = Path(corpus_root)
    root_dir.mkdir(parents=True, exist_ok=True)
    target = root_dir / release_name
    if staging.contains(target):
        raise CorpusError("the release directory must not lie inside staging", path=target)
    _remove_stale_temp_dirs(root_dir, release_name)
    tmp = _make_temp_dir(root_dir, release_name)
    try:
        transfer = _populate(staging, tmp / "data")
        write_index_parquet(table, tmp / "data" / INDEX_NAME)
        _make_readable(tmp / "data", payload)
        content = _content(cache.hash_files(tmp, payload), **common)
        diff = _record_diff(record_dir, content.entries)
        if diff is not None and not diff.identical:
            _refuse_changed_version(version, record_dir, diff)
        if target.exists():
            _check_existing(target, content)
            status, how = "unchanged", None
        else:
            write_tag_files(tmp, content.tag_files)
            try:
                os.rename(tmp, target)
            except OSError as exc:
                raise CorpusError(
                    f"cannot move the release into place: {exc.strerror}", path=target
                ) from exc
            status, how = "created", transfer
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    _write_record(record_dir, content)
    cache.save()
    return _result(
        name, version, status, target, record_dir, content, table, how, None, stale, cache
    )


def _result(
    name: str,
    version: str,
    status: str,
    release_dir: Path | None,
    record_dir: Path,
    content: _Content,
    table: pa.Table,
    transfer: str | None,
    diff: ManifestDiff | None,
    stale: Sequence[str] = (),
    cache: DigestCache | None = None,
) -> ReleaseResult:
    return ReleaseResult(
        name=name,
        version=version,
        root_sha256=content.root,
        status=status,
        release_dir=release_dir,
        record_dir=record_dir,
        n_files=len(content.entries),
        total_bytes=content.total_bytes,
        n_utterances=table.num_rows,
        subtrees=content.subtrees,
        transfer=transfer,
        record_diff=diff,
        stale_temps=tuple(stale),
        digests_reused=0 if cache is None else cache.hits,
        digests_hashed=0 if cache is None else cache.misses,
    )
