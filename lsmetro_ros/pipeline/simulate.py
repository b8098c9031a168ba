"""The simulated bag's files besides the recording: the ground truth and the certificates
that ``lsmetro simulate`` writes into the bag folder (``truth.yaml``,
``calibration_true.yaml``, ``field_true.yaml``, ``certificates.yaml``), and the error of a
graph that did not deliver.  The DDS graph itself runs in nodes/_simgraph.py.
"""
from __future__ import annotations

from pathlib import Path

from lsmetro_ros.core.plain import to_plain as _plain
from lsmetro_ros.errors import LsmetroError

#: what ``lsmetro simulate`` writes in its manifest (io/outputs.py): reused only by itself
COMMAND = 'lsmetro simulate'


class SimulationError(LsmetroError):
    """The simulated graph did not deliver what was expected (names what is missing)."""


def write_truth_files(cell, out: Path, *, scenario: str, seed: int) -> None:
    """truth.yaml, calibration_true.yaml, field_true.yaml inside the bag directory."""
    from lsmetro_ros.io.extrinsics import Calibration, Field, write_calibration, write_field
    from lsmetro_ros.io.fileio import file_sha256, provenance, write_yaml_atomic

    prov = provenance('lsmetro simulate (ground truth)')
    prov.update({'scenario': str(scenario), 'seed': int(seed),
                 'bag_mcap_sha256': {p.name: file_sha256(p) for p in sorted(out.glob('*.mcap'))}})
    truth = cell.truth() if hasattr(cell, 'truth') else {}
    write_yaml_atomic(out / 'truth.yaml', _plain({'format': 'lsmetro-truth', 'version': 1,
                                                  'provenance': prov, **(truth or {})}))
    calib = _optional(cell, 'true_calibration')
    if isinstance(calib, Calibration):
        calib.provenance = {**prov, **(calib.provenance or {})}
        write_calibration(out / 'calibration_true.yaml', calib)
    fld = _optional(cell, 'true_field')
    if isinstance(fld, Field):
        fld.provenance = {**prov, **(fld.provenance or {})}
        write_field(out / 'field_true.yaml', fld)
    certs = _optional(cell, 'certificates')
    if certs:
        # what a user has on paper: the CMM certificates of the artifacts and of the rig
        # (bars, MNCT, metric tool, ICS nests); the field builder and the calibration read
        # them from here (not truth: nothing of the run's ground truth is in it)
        write_yaml_atomic(out / 'certificates.yaml', _plain({
            'format': 'lsmetro-certificates', 'version': 1,
            'provenance': provenance('CMM certificates of the simulated artifacts'),
            **certs}))


def _optional(cell, method: str):
    """``cell.<method>()``, or None where the cell lacks it or the scenario has none (e.g.
    no scanner rig: no calibration_true.yaml)."""
    if not hasattr(cell, method):
        return None
    try:
        return getattr(cell, method)()
    except LsmetroError:
        return None
