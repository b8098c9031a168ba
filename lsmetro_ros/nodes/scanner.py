"""``scanner``: the simulated structured-light scanner of a scenario, on sim time.

Publishes ``/scanner/points`` (sensor_msgs/PointCloud2, frame ``scanner``: x y z float32 (m)
and intensity float32; stamp = exposure mid-time) and ``/scanner/info`` (std_msgs/String,
JSON ``{"scan_id", "stamp_ns", "exposure_ns", "viewpoint", "station"}``, one per scan), plus
the scanner's ``/sim/truth/...`` events.

Each event of ``Cell(scenario, seed).events(instrument='scanner')`` is published when
``/clock`` passes its stamp.  Parameters (config/params/scanner.yaml):

* ``scenario`` (str, ``'rlshs-field'``), ``seed`` (int, 0), ``end_time`` (float, 0.0 s = the
  whole plan), ``depth`` (int, 1000), ``diagnostics_period`` (float, 1.0 s sim),
  ``use_sim_time`` (bool, true): as for every simulated instrument.
* ``decimate`` (int, 1): publish every ``decimate``-th point of each cloud.
* ``max_points`` (int, 0): the simulated scanner's cap on points per cloud (a Cell option:
  the sim thins the grid); 0 = the instrument file's.
* ``grid_spacing`` (float, 0.0 m): the scanner's XY grid spacing (a Cell option, coarser
  grids keep golden bags small); 0 = the instrument file's.
"""
from __future__ import annotations

from typing import ClassVar

from lsmetro_ros.nodes import _common as C


def decimate_cloud(points, *, decimate: int = 1):
    """Every ``decimate``-th row of a structured cloud (N,) (a view)."""
    return points[::max(1, int(decimate))]


class ScannerNode(C.SimInstrumentNode):
    """Publishes the scanner events of the cell (clouds optionally decimated)."""

    instrument = 'scanner'
    cell_instruments = ('scanner',)
    extra_params: ClassVar[dict[str, C.Param]] = {
        'decimate': C.Param(1, 'publish every decimate-th point of each cloud', '[1, 1000000]'),
        'max_points': C.Param(0, "the simulated scanner's cap on points per cloud (the sim "
                            "thins its grid); 0 = the instrument file's", '[0, 1000000000]',
                            read_only=True),
        'grid_spacing': C.Param(0.0, "the simulated scanner's XY grid spacing (m); 0 = the "
                              "instrument file's", '[0, 1]', read_only=True),
    }

    def cell_options(self):
        """The scanner's Cell options from the ``max_points`` and ``grid_spacing`` parameters."""
        return {'max_points': self.params['max_points'] or None,
                'grid_spacing_m': self.params['grid_spacing'] or None}

    def __init__(self, *, cell=None, **kwargs):
        super().__init__('scanner', cell=cell, **kwargs)

    def transform(self, topic: str, payload):
        """Decimate ``/scanner/points`` clouds by ``decimate``; other payloads unchanged."""
        if topic != '/scanner/points' or self.params['decimate'] == 1:
            return payload
        from lsmetro_ros.io.messages import cloud_of_payload

        cloud = decimate_cloud(cloud_of_payload(payload), decimate=self.params['decimate'])
        return {'frame_id': payload['frame_id'], 'cloud': cloud}


def main(args=None) -> int:
    return C.run_node(ScannerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
