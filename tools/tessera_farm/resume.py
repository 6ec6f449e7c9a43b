"""Which frames of a range a farm job keeps when the same command runs again (tessera_farm.job).

Every job beside the output leaves per-frame records (frame_records); the newest record of a
frame says which job's settings wrote it, what its files were (size, time, SHA-256) and what
external files it read (textures, libraries, caches: frame_inputs). A frame is kept when its
files are as recorded and its inputs unchanged; a frame whose file no longer matches, or one
of whose inputs changed, is rendered again, and the command says why. A frame that other
settings wrote is an error (a resumed render would keep it) unless ``--overwrite``.
"""
from __future__ import annotations

import hashlib
import json
import os

from tessera_tools.frame_records import same_state
from tessera_tools.render_frames import frame_files

from .task import JOB_FOLDER, attempts, frame_done, read_frame_records

# What decides a frame's files: jobs that differ only in their range, threads or chunk share frames.
PIXEL_KEYS = ("blend", "blend_sha256", "tessera", "output", "samples", "render_args")


def frames_key(job: dict):
    """A digest of what decides the job's frames (PIXEL_KEYS); None for a manifest that lacks them."""
    if any(k not in job for k in PIXEL_KEYS):
        return None
    return hashlib.sha256(json.dumps({k: job[k] for k in PIXEL_KEYS}, sort_keys=True).encode()).hexdigest()[:16]


def frame_owners(job: dict) -> dict:
    """frame -> (frames_key, manifest, record) of the newest record of the frame written into
    this output, among the records of every job whose manifest is beside it; a frame no job
    recorded is absent."""
    root = os.path.join(os.path.dirname(job["output"]), JOB_FOLDER)
    latest: dict = {}
    for name in sorted(os.listdir(root)) if os.path.isdir(root) else ():
        try:
            with open(os.path.join(root, name, "manifest.json")) as f:
                manifest = json.load(f)
        except (OSError, ValueError):
            continue
        if manifest.get("output") != job["output"]:
            continue
        key = frames_key(manifest)
        for rec in attempts(manifest).values():
            for attempt in rec:
                for frame in read_frame_records(attempt.get("frames", "")):
                    when = frame.get("time", attempt.get("start", 0.0))
                    if frame["frame"] not in latest or when >= latest[frame["frame"]][0]:
                        latest[frame["frame"]] = (when, key, manifest, frame)
    return {n: (key, manifest, frame) for n, (_, key, manifest, frame) in latest.items()}


def _differences(ours: dict, theirs: dict) -> str:
    said = []
    if theirs.get("blend_sha256") != ours["blend_sha256"]:
        said.append("the .blend has changed" if theirs.get("blend") == ours["blend"] else
                    f"another .blend ({theirs.get('blend')})")
    if theirs.get("render_args") != ours["render_args"]:
        said.append(f"options {' '.join(theirs.get('render_args') or []) or '(none)'} instead of "
                    f"{' '.join(ours['render_args']) or '(none)'}")
    if theirs.get("tessera") != ours["tessera"]:
        said.append(f"Tessera {theirs.get('tessera')} instead of {ours['tessera']}")
    if theirs.get("samples") != ours["samples"]:
        said.append("data-set samples" if theirs.get("samples") else "images")
    return "; ".join(said) or "other settings"


def _changed_input(record, hashed: dict):
    """The first external file of the frame's record that is no longer as recorded, or None."""
    for path, state in sorted(((record or {}).get("inputs") or {}).items()):
        if not same_state(path, state, hashed):
            return path
    return None


def check_frames(job: dict, frames, overwrite: bool, log=print) -> tuple:
    """(existing, redo): the range's frames whose files are all there, and of those the ones
    to render again: files that no longer match their record, inputs changed since, or (with
    ``overwrite``) frames that other settings, or no recorded job, wrote. Without
    ``overwrite`` a frame of other settings is a ValueError: resuming would keep it."""
    owners = frame_owners(job)
    hashed: dict = {}
    existing = [n for n in frames if all(os.path.exists(p) for p in frame_files(job["output"], n, job["samples"]))]
    broken, stale, intact = [], {}, []
    for n in existing:
        record = owners.get(n, (None, None, None))[2]
        if not frame_done(job, n, record, hashed):
            broken.append(n)
        else:
            intact.append(n)
    foreign = [n for n in intact if n in owners and owners[n][0] != job["frames_key"]]
    if foreign and not overwrite:
        theirs = owners[foreign[0]][1]
        raise ValueError(
            f"-o {job['output']!r}: {len(foreign)} of these frames (first: {foreign[0]}) were rendered with other "
            f"settings ({_differences(job, theirs)}), and a resumed render would keep them; render to another "
            f"folder, or give --overwrite to render them again")
    unknown = [n for n in intact if n not in owners] if overwrite else []
    for n in intact:
        if n not in foreign and n in owners:
            path = _changed_input(owners[n][2], hashed)
            if path is not None:
                stale.setdefault(path, []).append(n)
    if broken:
        log(f"{_count(broken)} ({_listed(broken)}): a file no longer matches its record; rendered again")
    for path, numbers in stale.items():
        log(f"{_count(numbers)} ({_listed(numbers)}): {path} has changed since it was rendered; rendered again")
    redo = set(broken) | set(foreign) | set(unknown) | {n for numbers in stale.values() for n in numbers}
    return existing, sorted(redo)


def _count(numbers) -> str:
    return f"{len(numbers)} frame" + ("s" if len(numbers) > 1 else "")


def _listed(numbers, most: int = 8) -> str:
    shown = ", ".join(map(str, numbers[:most]))
    return f"frame {shown}" if len(numbers) == 1 else f"frames {shown}" + (", ..." if len(numbers) > most else "")
