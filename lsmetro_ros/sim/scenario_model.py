"""What a validated scenario is: its artifacts, their elements and the scenario itself."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lsmetro_ros.sim.instruments import InstrumentSpec

#: tracker ``kind`` codes of docs/interfaces.md
KINDS = {'gcp': 0, 'ics': 1, 'mnct': 2, 'artifact_sphere': 3, 'monument': 4}
ELEMENT_TYPES = ('nest', 'ceramic_sphere', 'tooling_ball', 'plane_patch', 'cylinder')


@dataclass
class Element:
    """One element of an artifact, in the artifact frame (certificate values, metres)."""

    id: int                      # global id (artifact id_base + local id)
    type: str                    # one of ELEMENT_TYPES
    xyz: np.ndarray              # centre (nest / sphere / patch), base (cylinder)
    radius: float = 0.0          # sphere or ball radius; cylinder radius
    normal: np.ndarray | None = None   # patch normal / cylinder axis / stem direction
    x_axis: np.ndarray | None = None
    size: tuple[float, float] = (0.0, 0.0)
    thickness: float = 0.0
    length: float = 0.0
    holes: list[dict] = field(default_factory=list)   # {id (global), uv (2,), diameter}
    scan_ball: bool = False      # nest: a ceramic ball of the same size is scanned
    stem: float = 0.0            # sphere: stem length (cylinder of 0.3 r) along -normal
    igps_receiver: bool = False  # nest (monument): the iGPS also measures it


@dataclass
class Artifact:
    """A rigid group of elements with its true pose in ``world`` and its kind."""

    name: str
    type: str
    T_world_artifact: np.ndarray
    kind: int
    elements: list[Element]
    calibration_sigma: float     # k=1 uncertainty of certificate coordinates' distances (m)
    certified: bool
    occludes: bool

    def nest_ids(self) -> list[int]:
        """Ids of the SMR nests of this artifact."""
        return [e.id for e in self.elements if e.type == 'nest']


@dataclass
class Scenario:
    """A validated scenario (see docs/sim.md)."""

    name: str
    path: Path
    description: str
    source: str
    world_frame: str
    volume: tuple[np.ndarray, np.ndarray]
    instruments: dict[str, InstrumentSpec]
    stations: dict[str, np.ndarray]            # tracker_<k> -> T_world_tracker_k (true)
    artifacts: list[Artifact]
    rig: dict[str, Any]
    igps: dict[str, Any]
    plan: dict[str, Any]
    options: dict[str, Any]
    raw: dict[str, Any]

    def artifact(self, name: str) -> Artifact:
        """The artifact called ``name`` (KeyError if there is none)."""
        for a in self.artifacts:
            if a.name == name:
                return a
        raise KeyError(name)

    def elements(self) -> dict[int, tuple[Artifact, Element]]:
        """Every element by global id."""
        return {e.id: (a, e) for a in self.artifacts for e in a.elements}
