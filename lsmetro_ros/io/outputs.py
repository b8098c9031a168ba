"""Outputs that never destroy anything: every command that writes goes through here.

Rules (issue 10, "Outputs never destroy anything"):

* an output folder that exists, is not empty and was not made by the same command is
  refused (:class:`OutputError`, exit 1, naming it) unless ``force``; even then only the
  entries the command writes are replaced, everything else in the folder stays;
* a folder a command made carries a small manifest (:data:`MANIFEST`: the command and the
  entries it wrote), by which the same command recognises it and may reuse it (its old
  entries that the new run does not write are removed, nothing else);
* an output equal to an input, or inside an input folder (a bag), is refused;
* outputs are written beside their target (in a hidden ``.NAME.partial-PID``) and renamed
  into place when complete; a command that fails removes its partial output, so that
  nothing that looks like a valid result is left behind.

:func:`staged_dir` stages a folder (a bag, a report), :func:`staged_files` one or more
files written together (a field file and its report); :func:`claim_dir` marks a folder
that a long command fills step by step (the demo), each step staging its own outputs.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path

from lsmetro_ros.errors import LsmetroError

#: the manifest a command writes into the folders it makes
MANIFEST = '.lsmetro-output.json'
_FORMAT = 'lsmetro-output'


class OutputError(LsmetroError):
    """An output that would overwrite or mix with something the command did not make."""

    def __init__(self, option: str, path: object, problem: str):
        self.option, self.path, self.problem = option, str(path), problem
        super().__init__(f'{option} {path}: {problem}')


def _abs(path) -> Path:
    return Path(os.path.abspath(Path(path).expanduser())).resolve()


def check_not_input(target, inputs: Iterable = (), *, option: str = '--out') -> Path:
    """Refuse ``target`` when it is one of ``inputs`` or lies inside an input folder."""
    t = _abs(target)
    for inp in inputs:
        if inp is None:
            continue
        i = _abs(inp)
        if t == i:
            raise OutputError(option, target, f'is the input {inp}; choose another path')
        if i.is_dir() and i in t.parents:
            raise OutputError(option, target, f'is inside the input folder {inp} (a bag or '
                              'input folder is never written into); choose a path outside it')
    return t


def read_manifest(folder) -> dict | None:
    """The manifest of a folder a command made, or None."""
    p = Path(folder) / MANIFEST
    try:
        data = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get('format') != _FORMAT:
        return None
    return data


def _write_manifest(folder: Path, command: str, entries) -> None:
    tmp = folder / f'{MANIFEST}.partial-{os.getpid()}'
    tmp.write_text(json.dumps({'format': _FORMAT, 'version': 1, 'command': command,
                               'entries': sorted(set(entries))}, indent=1) + '\n')
    os.replace(tmp, folder / MANIFEST)


def prepare_output_dir(path, *, command: str, force: bool = False, inputs: Iterable = (),
                       option: str = '--out', reuse: bool = True) -> list[str]:
    """Check that ``command`` may write the folder ``path``; returns the entries its
    earlier run wrote there (from the manifest; empty for a new or foreign folder).

    Refused (:class:`OutputError`): a path that is a file; an input or a path inside an
    input folder; an existing non-empty folder without this command's manifest, unless
    ``force``; with ``reuse=False`` (a recording: a bag), any non-empty folder unless
    ``force``."""
    p = Path(path)
    check_not_input(p, inputs, option=option)
    if p.exists() and not p.is_dir():
        raise OutputError(option, path, 'is an existing file, not a folder')
    if not p.is_dir() or not any(p.iterdir()):
        return []
    man = read_manifest(p)
    ours = man is not None and man.get('command') == command
    if not (force or (reuse and ours)):
        who = f' (made by `{man["command"]}`)' if man is not None else ''
        why = f', and `{command}` did not make it' if reuse else ''
        raise OutputError(option, path, f'exists and is not empty{who}{why}; choose a new '
                          'folder, or --force to replace only the files this command writes')
    return [str(e) for e in man.get('entries', [])] if ours else []


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    elif p.exists() or p.is_symlink():
        p.unlink()


def _commit_dir(stage: Path, target: Path, command: str, old_entries: list[str]) -> None:
    entries = sorted(e.name for e in stage.iterdir() if e.name != MANIFEST)
    _write_manifest(stage, command, entries)
    if target.is_dir() and not any(target.iterdir()):
        target.rmdir()
    if not target.exists():
        os.rename(stage, target)       # the whole folder appears at once
        return
    # an existing folder (ours, or --force): replace only what this run wrote, entry by
    # entry; a folder entry is swapped in whole (the old one renamed away, then removed)
    for name in [*entries, MANIFEST]:
        src, dst = stage / name, target / name
        if dst.is_dir() and not dst.is_symlink():
            old = target / f'.{name}.old-{os.getpid()}'
            dst.rename(old)
            src.rename(dst)
            shutil.rmtree(old, ignore_errors=True)
        else:
            if src.is_dir() and (dst.exists() or dst.is_symlink()):
                dst.unlink()
            os.replace(src, dst)
    for name in set(old_entries) - set(entries) - {MANIFEST}:
        if '/' not in name and name not in ('', '.', '..'):
            _remove(target / name)
    stage.rmdir()


def _stage_path(target: Path) -> Path:
    """``PARENT/.NAME.partial-PID/NAME``: beside the target, under the target's own name (a
    bag writer names its MCAP file after its folder)."""
    t = _abs(target)
    return t.parent / f'.{t.name}.partial-{os.getpid()}' / t.name


def _remove_leftovers(target: Path) -> None:
    """Staging folders of ``target`` left by killed runs (their process is gone)."""
    for p in target.parent.glob(f'.{target.name}.partial-*'):
        try:
            pid = int(p.name.rsplit('-', 1)[1])
        except ValueError:
            continue
        if pid != os.getpid():
            try:
                os.kill(pid, 0)
                continue                # a live run (perhaps another command) owns it
            except ProcessLookupError:
                pass
            except PermissionError:
                continue
        _remove(p)


@contextlib.contextmanager
def staged_dir(path, *, command: str, force: bool = False, inputs: Iterable = (),
               option: str = '--out', make: bool = True, reuse: bool = True) -> Iterator[Path]:
    """Write the folder ``path`` through a staging folder beside it.

    Yields the staging folder (created when ``make``; else left for a writer that must
    create it itself, such as the bag writer).  On success its entries replace those of
    ``path`` (see the module docstring); on any exception the staging folder is removed and
    ``path`` is left as it was."""
    old = prepare_output_dir(path, command=command, force=force, inputs=inputs, option=option,
                             reuse=reuse)
    target = _abs(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    stage = _stage_path(target)
    _remove_leftovers(target)
    stage.parent.mkdir()
    if make:
        stage.mkdir()
    try:
        yield stage
        if not stage.is_dir():
            raise OutputError(option, path, 'the command wrote nothing')
        _commit_dir(stage, target, command, old)
    finally:
        _remove(stage.parent)


def check_files(*paths, inputs: Iterable = (), option: str = '--out') -> None:
    """Refuse file outputs (None entries skipped) that are inputs, lie inside an input
    folder or are existing folders: a command calls this before its work, so that it fails
    at once, and :func:`staged_files` again when it writes."""
    for p in paths:
        if p is None:
            continue
        if check_not_input(p, inputs, option=option).is_dir():
            raise OutputError(option, p, 'is an existing folder, not a file')


@contextlib.contextmanager
def staged_files(*paths, inputs: Iterable = (), option: str = '--out') -> Iterator[list[Path]]:
    """Write files that belong together (None entries are skipped and yield None).

    Yields one temporary path beside each target (same suffix); when the block succeeds
    they are renamed into place, on any exception they are removed and the targets are
    left as they were."""
    tmps: list[Path | None] = []
    check_files(*paths, inputs=inputs, option=option)
    for p in paths:
        if p is None:
            tmps.append(None)
            continue
        t = _abs(p)
        t.parent.mkdir(parents=True, exist_ok=True)
        tmps.append(t.parent / f'.{t.stem}.partial-{os.getpid()}{t.suffix}')
    try:
        yield tmps
        for p, tmp in zip(paths, tmps, strict=True):
            if tmp is not None:
                if not tmp.exists():
                    raise OutputError(option, p, 'the command wrote nothing')
        for p, tmp in zip(paths, tmps, strict=True):
            if tmp is not None:
                os.replace(tmp, _abs(p))
    finally:
        for tmp in tmps:
            if tmp is not None and tmp.exists():
                tmp.unlink()


def claim_dir(path, *, command: str, entries: Iterable[str], force: bool = False,
              inputs: Iterable = (), option: str = '--out') -> Path:
    """Make (or reuse) the folder ``path`` for a command that fills it step by step.

    ``entries`` are the names the command writes into it; an earlier run's entries that
    are not among them are removed, and so is ``entries``' summary of a previous run, which
    the caller names first (e.g. ``summary.json``): it is written again only when the
    command completes."""
    entries = list(entries)
    old = prepare_output_dir(path, command=command, force=force, inputs=inputs,
                             option=option)
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    for name in set(old) - set(entries):
        if '/' not in name and name not in ('', '.', '..', MANIFEST):
            _remove(p / name)
    if entries and (p / entries[0]).is_file() and entries[0] in old:
        (p / entries[0]).unlink()
    _write_manifest(p, command, entries)
    return p
